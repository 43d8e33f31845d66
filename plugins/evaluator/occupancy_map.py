"""An occupancy map to draw trajectories over: the last OccupancyGrid on a recording's key, or a
map_server map (a YAML file naming a PGM image, as ROS's map_server and nav2_map_server save).

map_server YAML keys: ``image`` (path relative to the YAML), ``resolution`` (m/pixel),
``origin`` [x, y, yaw] (pose of the lower-left pixel), ``negate``, ``occupied_thresh`` and
``free_thresh``; a pixel's occupancy is p = (255 − value)/255 (value/255 when negated).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class MapError(ValueError):
    """A map that cannot be read."""


@dataclass(frozen=True)
class GridMap:
    """``cells`` is height×width int8 like OccupancyGrid.data: row 0 at the lowest y, 0–100
    occupancy in percent, −1 unknown. ``origin`` is the (x, y) of cell (0, 0)'s outer corner."""

    cells: np.ndarray
    resolution: float
    origin: tuple[float, float]
    frame: str = "map"

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) in metres, for matplotlib's imshow."""
        h, w = self.cells.shape
        x0, y0 = self.origin
        return x0, x0 + w * self.resolution, y0, y0 + h * self.resolution

    def image(self) -> np.ndarray:
        """Grey levels for display: free white, occupied black, unknown mid grey."""
        c = self.cells.astype(float)
        return np.where(c < 0, 0.75, 1.0 - np.clip(c, 0, 100) / 100.0)

    @classmethod
    def from_message(cls, msg) -> "GridMap":
        yaw = msg.info.origin.orientation.yaw()
        if abs(yaw) > 1e-6:
            raise MapError(f"an occupancy grid rotated by {math.degrees(yaw):.1f}° is not supported")
        o = msg.info.origin.position
        return cls(np.asarray(msg.data, dtype=np.int8), float(msg.info.resolution), (o.x, o.y),
                   msg.header.frame_id or "map")

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> "GridMap":
        import cv2
        import yaml
        path = Path(path)
        try:
            meta = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as e:
            raise MapError(f"cannot read map {path}: {e}") from None
        if not isinstance(meta, dict):
            raise MapError(f"{path}: not a map_server YAML (a mapping with image, resolution, origin)")
        missing = [k for k in ("image", "resolution", "origin") if k not in meta]
        if missing:
            raise MapError(f"{path}: missing {', '.join(missing)}")
        image = path.parent / str(meta["image"])
        pixels = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
        if pixels is None:
            raise MapError(f"{path}: cannot read its image {image}")
        try:
            resolution = float(meta["resolution"])
            ox, oy, oyaw = (float(v) for v in meta["origin"])
            occupied, free = float(meta.get("occupied_thresh", 0.65)), float(meta.get("free_thresh", 0.196))
        except (TypeError, ValueError):
            raise MapError(f"{path}: resolution, origin [x, y, yaw] and thresholds must be numbers") from None
        if not resolution > 0:
            raise MapError(f"{path}: resolution must be positive")
        if abs(oyaw) > 1e-6:
            raise MapError(f"{path}: a map origin rotated by {math.degrees(oyaw):.1f}° is not supported")
        p = pixels.astype(float) / 255.0
        p = p if meta.get("negate", 0) else 1.0 - p
        cells = np.where(p > occupied, 100, np.where(p < free, 0, -1)).astype(np.int8)
        return cls(cells[::-1].copy(), resolution, (ox, oy))   # image row 0 is the top (highest y)
