"""Pyramidal Lucas–Kanade tracking with a forward–backward check: the temporal tracking of the
keyframe's corners from one left image to the next, and the left→right search of the stereo match."""

from __future__ import annotations

import cv2
import numpy as np

from sojourn.plugins.visual_odometry.config import TrackingConfig


def klt(a: np.ndarray, b: np.ndarray, pts: np.ndarray, guess: np.ndarray | None, cfg: TrackingConfig,
        check_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Track ``pts`` (N×2 float32) from image ``a`` into ``b``, starting at ``guess`` if given;
    returns the tracked pixels and a mask of those that were found, stayed inside ``b`` and
    come back within ``check_px`` when tracked from ``b`` to ``a``."""
    if len(pts) == 0:
        return pts.copy(), np.zeros(0, bool)
    win, crit = (cfg.window_px, cfg.window_px), (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
    flags = cv2.OPTFLOW_USE_INITIAL_FLOW if guess is not None else 0
    start = np.ascontiguousarray(guess if guess is not None else pts, dtype=np.float32).copy()
    fwd, ok, _ = cv2.calcOpticalFlowPyrLK(a, b, pts, start, winSize=win, maxLevel=cfg.levels, criteria=crit,
                                          flags=flags, minEigThreshold=cfg.min_eigen)
    back, ok_back, _ = cv2.calcOpticalFlowPyrLK(b, a, fwd, pts.copy(), winSize=win, maxLevel=cfg.levels,
                                                criteria=crit, flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
                                                minEigThreshold=cfg.min_eigen)
    h, w = b.shape
    good = (ok.ravel() == 1) & (ok_back.ravel() == 1) & (np.linalg.norm(back - pts, axis=1) < check_px)
    good &= (fwd[:, 0] >= 0) & (fwd[:, 0] <= w - 1) & (fwd[:, 1] >= 0) & (fwd[:, 1] <= h - 1)
    return fwd, good
