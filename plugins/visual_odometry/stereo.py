"""3-D points of left-image corners from their matches in the right image of a rectified pair.

A match is found by pyramidal Lucas–Kanade from left to right (sub-pixel, and cheap for a few
hundred corners), then held to what a rectified pair allows: the same row (epipolar constraint),
a disparity d = u_left − u_right within limits, and a right→left round trip that comes back.
Depth is z = fx · b / d (the rectified-stereo relation, e.g. Hartley & Zisserman §9.2)."""

from __future__ import annotations

import numpy as np

from sojourn.plugins.visual_odometry.config import StereoConfig, TrackingConfig
from sojourn.plugins.visual_odometry.rig import StereoRig
from sojourn.plugins.visual_odometry.tracking import klt


def triangulate(left: np.ndarray, right: np.ndarray, corners: np.ndarray, rig: StereoRig,
                cfg: StereoConfig, tracking: TrackingConfig) -> tuple[np.ndarray, np.ndarray]:
    """The corners that have a valid right match (M×2 float32) and their points in the left
    optical frame (M×3 float64)."""
    if cfg.window_px is not None and cfg.window_px != tracking.window_px:
        tracking = tracking.model_copy(update={"window_px": cfg.window_px})
    matched, good = klt(left, right, corners, None, tracking, cfg.max_check_error_px)
    d = corners[:, 0] - matched[:, 0]
    good &= np.abs(matched[:, 1] - corners[:, 1]) <= cfg.max_row_error_px
    good &= (d >= cfg.min_disparity_px) & (d <= cfg.max_disparity_px)
    pixels = corners[good]
    return pixels, rig.back_project(pixels.astype(np.float64), rig.fx_b / d[good].astype(np.float64))
