"""Corner detection spread over the image: Shi–Tomasi corners bucketed into a grid."""

from __future__ import annotations

import cv2
import numpy as np

from sojourn.plugins.visual_odometry.config import FeatureConfig


def detect_corners(image: np.ndarray, cfg: FeatureConfig) -> np.ndarray:
    """Up to ``per_cell`` of the strongest corners in each grid cell, N×2 float32 pixels.

    One whole-image ``goodFeaturesToTrack`` call (its output is sorted by strength), then a stable
    sort by cell keeps each cell's first ``per_cell``: a textured rock cannot crowd out the ground."""
    h, w = image.shape
    mask = np.zeros_like(image)
    b = cfg.border_px
    mask[b:h - b, b:w - b] = 255
    most = cfg.grid_cols * cfg.grid_rows * cfg.per_cell * 4
    found = cv2.goodFeaturesToTrack(image, maxCorners=most, qualityLevel=cfg.quality,
                                    minDistance=cfg.min_distance_px, mask=mask, blockSize=5)
    if found is None:
        return np.empty((0, 2), np.float32)
    corners = found.reshape(-1, 2)
    col = np.minimum((corners[:, 0] * cfg.grid_cols / w).astype(int), cfg.grid_cols - 1)
    row = np.minimum((corners[:, 1] * cfg.grid_rows / h).astype(int), cfg.grid_rows - 1)
    cell = row * cfg.grid_cols + col
    order = np.argsort(cell, kind="stable")       # by cell, strongest first within each
    sorted_cells = cell[order]
    first = np.searchsorted(sorted_cells, sorted_cells, side="left")
    rank = np.arange(len(order)) - first          # rank of each corner within its cell
    return np.ascontiguousarray(corners[order[rank < cfg.per_cell]], dtype=np.float32)
