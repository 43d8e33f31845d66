"""Probability grids: the submaps that scans are matched against, and the map the SLAM publishes.

A grid stores the log-odds of occupancy per cell (Hess et al. 2016, §IV-A: a hit or a miss
multiplies the odds of a cell by a fixed factor, once per scan). It grows in blocks as scans reach
beyond it, so a user never sizes a map in advance. Cell (row, col) covers
``[origin + col·res, origin + (col+1)·res) × [origin_y + row·res, ...)``: row 0 at the lowest y,
as ROS's OccupancyGrid and the map_server files.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from pydantic import Field

from sojourn.core.params import Settings

#: Cells added on each side when a grid grows: amortises the copies of a growing map.
_GROW_CELLS = 64


class GridConfig(Settings):
    resolution: float = Field(0.05, gt=0, description="cell size, m")
    hit_probability: float = Field(0.62, gt=0.5, lt=1, description="P(occupied) a cell moves towards per scan "
                                   "that ends a beam in it")
    miss_probability: float = Field(0.45, gt=0, lt=0.5, description="P(occupied) a cell moves towards per scan "
                                    "whose beam passes through it")
    min_probability: float = Field(0.12, gt=0, lt=0.5, description="clamp: a cell never gets surer of being free")
    max_probability: float = Field(0.97, gt=0.5, lt=1, description="clamp: a cell never gets surer of being occupied")
    hit_margin: float = Field(0.0, ge=0, description="the last m of a beam before its return is not marked free. "
                              "A beam grazing a wall crosses the wall's own cells before the one it ends in; "
                              "marking those free erodes the wall ahead of the scanner, and later scans then "
                              "match about 1 cm short on average along a corridor (bench/slam_bending.py, "
                              "tests/test_slam.py); 0.2 halves that (in a rock field the effect is within a "
                              "drive's spread; navigate_lidar.yaml sets it). It is 0 by default because sparse "
                              "short-range scans (the "
                              "depth camera's) match worse with it: their few returns are near and the cells "
                              "the margin leaves unknown are a large part of what they see")


def _logit(p: float) -> float:
    return math.log(p / (1 - p))


class ProbabilityGrid:
    """Log-odds occupancy on a growing, axis-aligned grid; 0 log-odds (p = 0.5) means unknown."""

    def __init__(self, config: GridConfig | None = None):
        self.config = c = config or GridConfig()
        self.res = c.resolution
        self.origin = np.zeros(2)            # world position of cell (0, 0)'s lower-left corner
        self.logodds = np.zeros((0, 0), np.float32)
        self.known = np.zeros((0, 0), bool)
        self._hit, self._miss = _logit(c.hit_probability), _logit(c.miss_probability)
        self._lo, self._hi = _logit(c.min_probability), _logit(c.max_probability)

    # -- geometry ------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.logodds.shape

    def cells(self, xy: np.ndarray) -> np.ndarray:
        """(row, col) integer cell of each point (N×2, world m); may lie outside the grid."""
        return np.floor((xy[:, ::-1] - self.origin[::-1]) / self.res).astype(np.int64)

    def _cover(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Grow so that the box [lo, hi] (world m) lies inside."""
        if self.logodds.size == 0:
            self.origin = np.floor(lo / self.res) * self.res - _GROW_CELLS * self.res
            size = np.ceil((hi - self.origin) / self.res).astype(int) + _GROW_CELLS
            self.logodds = np.zeros((size[1], size[0]), np.float32)
            self.known = np.zeros((size[1], size[0]), bool)
            return
        h, w = self.shape
        lo_cell = np.floor((lo - self.origin) / self.res).astype(int)
        hi_cell = np.floor((hi - self.origin) / self.res).astype(int)
        add_lo = np.where(lo_cell < 0, -lo_cell + _GROW_CELLS, 0)
        add_hi = np.where(hi_cell >= (w, h), hi_cell - (w, h) + 1 + _GROW_CELLS, 0)
        if not (add_lo.any() or add_hi.any()):
            return
        pad = ((add_lo[1], add_hi[1]), (add_lo[0], add_hi[0]))
        self.logodds = np.pad(self.logodds, pad)
        self.known = np.pad(self.known, pad)
        self.origin = self.origin - add_lo * self.res

    # -- updates -------------------------------------------------------------------------------
    def insert(self, origin: np.ndarray, hits: np.ndarray, misses_to: np.ndarray | None = None) -> None:
        """One scan from sensor position ``origin`` (2,): beams ending at ``hits`` (N×2) mark their
        end cell occupied and the cells before it free, up to ``hit_margin`` short of it; ``misses_to``
        (M×2) are the far ends of beams with no return, whose cells are all free. Each cell is updated
        at most once."""
        if len(hits) == 0 and (misses_to is None or len(misses_to) == 0):
            return
        free_to = hits
        if self.config.hit_margin > 0 and len(hits):
            d = hits - origin
            r = np.hypot(d[:, 0], d[:, 1])
            free_to = origin + d * (np.maximum(r - self.config.hit_margin, 0) / np.maximum(r, 1e-9))[:, None]
        ends = free_to if misses_to is None or len(misses_to) == 0 else np.vstack([free_to, misses_to])
        reach = np.vstack([hits, ends, origin[None]])
        self._cover(reach.min(0), reach.max(0))
        h, w = self.shape
        free = self._traverse(origin, ends)
        hit_cells = self.cells(hits)
        hit_flat = np.unique(hit_cells[:, 0] * w + hit_cells[:, 1])
        free_flat = free[~np.isin(free, hit_flat, assume_unique=True)]
        lo = self.logodds.reshape(-1)
        lo[free_flat] = np.maximum(lo[free_flat] + self._miss, self._lo)
        lo[hit_flat] = np.minimum(lo[hit_flat] + self._hit, self._hi)
        kn = self.known.reshape(-1)
        kn[free_flat] = True
        kn[hit_flat] = True

    def _traverse(self, origin: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Unique flat indices of the cells each beam crosses, its end cell included (the caller
        takes the hits out): Bresenham lines drawn by OpenCV in one call, at 1/16-cell precision,
        on a mask of the scan's bounding box."""
        rc = np.vstack([self.cells(origin[None]), self.cells(ends)])
        (r0, c0), (r1, c1) = rc.min(0), rc.max(0) + 1
        mask = np.zeros((r1 - r0, c1 - c0), np.uint8)
        corner = self.origin + np.array([c0, r0]) * self.res
        to_px = lambda xy: np.rint(((xy - corner) / self.res - 0.5) * 16).astype(np.int32)  # noqa: E731
        segments = np.empty((len(ends), 2, 2), np.int32)
        segments[:, 0] = to_px(origin[None])
        segments[:, 1] = to_px(ends)
        cv2.polylines(mask, list(segments), False, 1, 1, cv2.LINE_8, 4)
        rows, cols = np.nonzero(mask)
        return (rows + r0) * self.shape[1] + (cols + c0)

    # -- reading -------------------------------------------------------------------------------
    def probability(self) -> np.ndarray:
        """P(occupied) per cell, 0.5 where never observed."""
        return 1.0 / (1.0 + np.exp(-self.logodds))

    def to_occupancy(self) -> np.ndarray:
        """int8 percent as ROS's OccupancyGrid: 0–100, -1 where never observed."""
        out = np.rint(self.probability() * 100).astype(np.int8)
        out[~self.known] = -1
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World box (lower-left, upper-right) of the observed cells; the origin twice if none."""
        rows, cols = np.nonzero(self.known)
        if rows.size == 0:
            return self.origin.copy(), self.origin.copy()
        lo = self.origin + np.array([cols.min(), rows.min()]) * self.res
        hi = self.origin + np.array([cols.max() + 1, rows.max() + 1]) * self.res
        return lo, hi

    def cropped(self) -> "ProbabilityGrid":
        """A copy cut to the observed cells (the growth margins dropped), for output."""
        out = ProbabilityGrid(self.config)
        rows, cols = np.nonzero(self.known)
        if rows.size == 0:
            return out
        r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        out.logodds = self.logodds[r0:r1, c0:c1].copy()
        out.known = self.known[r0:r1, c0:c1].copy()
        out.origin = self.origin + np.array([c0, r0]) * self.res
        return out
