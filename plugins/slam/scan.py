"""From a range scan to the points the SLAM works with, in the rover's base frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

from sojourn.core.params import Settings


class ScanConfig(Settings):
    max_range: float = Field(12.0, gt=0, description="returns beyond this are treated as no return, m")
    min_range: float = Field(0.15, ge=0, description="returns nearer than this are dropped (the rover itself), m")
    missing_ray_length: float = Field(5.0, ge=0, description="a beam with no return marks this much free space "
                                      "(Cartographer's missing_data_ray_length); 0 marks none, m")
    voxel_size: float = Field(0.05, gt=0, description="points for local matching: one per cell of this size, m")
    loop_voxel_size: float = Field(0.10, gt=0, description="points for loop-closure search: coarser, m")
    loop_max_points: int = Field(250, ge=10, description="loop-closure search uses at most this many points")


@dataclass
class Scan:
    """One scan in the base frame: beam ends with a return, far ends of beams without one, and
    the sensor's position (the rays' origin)."""
    hits: np.ndarray        # N×2, m
    misses: np.ndarray      # M×2, m
    origin: np.ndarray      # (2,)

    @classmethod
    def from_ranges(cls, ranges: np.ndarray, angles: np.ndarray, config: ScanConfig,
                    sensor_pose: np.ndarray = np.zeros(3), range_min: float = 0.0,
                    range_max: float = np.inf) -> "Scan":
        """Ranges along ``angles`` (sensor frame) of a sensor at ``sensor_pose`` (x, y, θ in base).
        NaN, ±inf and out-of-limit readings are no return; ``range_min/max`` are the sensor's own."""
        ranges = np.asarray(ranges, dtype=np.float64)
        angles = np.asarray(angles, dtype=np.float64)
        lo = max(config.min_range, range_min)
        hi = min(config.max_range, range_max)
        finite = np.isfinite(ranges)
        hit = finite & (ranges >= lo) & (ranges <= hi)
        # +inf, and finite readings beyond the limit, say "nothing up to here": free space.
        miss = (np.isposinf(ranges) | (finite & (ranges > hi))) if config.missing_ray_length > 0 else np.zeros_like(hit)
        c, s = np.cos(sensor_pose[2]), np.sin(sensor_pose[2])
        origin = np.asarray(sensor_pose[:2], dtype=np.float64)

        def to_base(r: np.ndarray, a: np.ndarray) -> np.ndarray:
            x, y = r * np.cos(a), r * np.sin(a)
            return np.column_stack([c * x - s * y + origin[0], s * x + c * y + origin[1]])

        miss_len = min(config.missing_ray_length, hi)
        return cls(to_base(ranges[hit], angles[hit]), to_base(np.full(int(miss.sum()), miss_len), angles[miss]),
                   origin.copy())


def voxel_filter(points: np.ndarray, size: float) -> np.ndarray:
    """The mean of the points in each cell of a ``size`` grid, one point per occupied cell."""
    if len(points) == 0:
        return points.reshape(0, 2)
    cell = np.floor(points / size).astype(np.int64)
    cell -= cell.min(0)
    keys = cell[:, 0] * (int(cell[:, 1].max()) + 1) + cell[:, 1]
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    sums = np.column_stack([np.bincount(inverse, points[:, 0]), np.bincount(inverse, points[:, 1])])
    return sums / counts[:, None]


def spread_subsample(points: np.ndarray, max_points: int) -> np.ndarray:
    """At most ``max_points``, evenly spread over the input order (deterministic)."""
    if len(points) <= max_points:
        return points
    return points[np.linspace(0, len(points) - 1, max_points).round().astype(int)]
