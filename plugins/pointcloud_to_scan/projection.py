"""Stage 4: the two-dimensional scan (thesis §4.6): the points projected onto base_link's x–y plane
and resampled to bearings, so that the result is a LaserScan like the LiDAR's.

Beam i points at ``angle_min + i · angle_increment`` and reads a percentile of the ranges of the
points whose bearing rounds to it, by default the median. The thesis (and ROS's
pointcloud_to_laserscan) reads the nearest point (``reduce: nearest``), what a planar range sensor
would see; but a depth camera's noise grows with distance (a D435's σ ≈ 0.0025 z², 16 cm at 8 m),
and the nearest of several noisy points lies in front of the surface by more the farther the
surface is and the more points there are, so with the nearest point a rock seems to recede as the
rover approaches it and the matched chain comes out short (with every point, 3.9 % over the
figure-eight with a perfect prior; the median 0.3 %, docs/results.md). A beam with no point reads
+inf (no return, as the LiDAR's do). Points nearer than ``range_min`` or farther than
``range_max`` are left out, not reported as -inf/+inf: the camera cannot tell "too near".
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from sojourn.schemas import Header, LaserScan


class ScanConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    angle_min_deg: float = Field(-45.0, ge=-180, description="bearing of the first beam, degrees "
                                 "(counter-clockwise from base_link x); the D435's 86° field of view "
                                 "seen from base_link spans about ±43°")
    angle_max_deg: float = Field(45.0, le=180, description="bearing of the last beam, degrees")
    angle_increment_deg: float = Field(0.25, gt=0, description="between beams, degrees (a 5 cm cell "
                                       "at 11 m spans 0.25°)")
    range_min: float = Field(0.1, ge=0, description="m; nearer points are left out")
    range_max: float = Field(20.0, gt=0, description="m; farther points are left out (the ROI's 20 m)")
    reduce: Literal["nearest", "percentile"] = Field("percentile", description="what a beam reads of the "
                                                      "points on it: a percentile of their ranges (by default "
                                                      "the median: unbiased by the depth noise) or the nearest "
                                                      "(the thesis's)")
    percentile: float = Field(50.0, ge=0, le=100, description="reduce: percentile: the beam reads the point at "
                              "rank ⌊percentile/100 · (n − 1)⌋ of its n points sorted by range (0 = the nearest)")

    @model_validator(mode="after")
    def _consistent(self) -> "ScanConfig":
        if self.angle_max_deg <= self.angle_min_deg:
            raise ValueError(f"angle_max_deg {self.angle_max_deg} is not above angle_min_deg {self.angle_min_deg}")
        if self.range_min >= self.range_max:
            raise ValueError(f"range_min {self.range_min} is not below range_max {self.range_max}")
        return self

    @property
    def beams(self) -> int:
        return int(math.floor((self.angle_max_deg - self.angle_min_deg) / self.angle_increment_deg + 1e-9)) + 1


def project(points: np.ndarray, cfg: ScanConfig) -> np.ndarray:
    """float32 ranges, one per beam: the nearest point (N×3 or N×2, x and y used) per bearing."""
    ranges = np.full(cfg.beams, np.inf, dtype=np.float32)
    if len(points) == 0:
        return ranges
    x, y = points[:, 0].astype(np.float64), points[:, 1].astype(np.float64)
    r = np.hypot(x, y)
    beam = np.rint((np.degrees(np.arctan2(y, x)) - cfg.angle_min_deg) / cfg.angle_increment_deg).astype(np.int64)
    ok = (beam >= 0) & (beam < cfg.beams) & (r >= cfg.range_min) & (r <= cfg.range_max)
    if cfg.reduce == "nearest":
        np.minimum.at(ranges, beam[ok], r[ok].astype(np.float32))
        return ranges
    if not ok.any():
        return ranges
    order = np.lexsort((r[ok], beam[ok]))                # by beam, then by range within a beam
    beam, r = beam[ok][order], r[ok][order]
    first = np.flatnonzero(np.r_[True, beam[1:] != beam[:-1]])
    count = np.diff(np.r_[first, len(beam)])
    ranges[beam[first]] = r[first + np.floor(cfg.percentile / 100 * (count - 1)).astype(np.int64)]
    return ranges


def to_scan(ranges: np.ndarray, cfg: ScanConfig, header: Header, scan_time: float = 0.0) -> LaserScan:
    inc = math.radians(cfg.angle_increment_deg)
    a0 = math.radians(cfg.angle_min_deg)
    return LaserScan(header=header, angle_min=a0, angle_max=a0 + inc * (len(ranges) - 1), angle_increment=inc,
                     scan_time=scan_time, range_min=cfg.range_min, range_max=cfg.range_max, ranges=ranges)
