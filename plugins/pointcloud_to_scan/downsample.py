"""Stage 3: down-sampling (thesis §4.5.3): optionally a random fraction of the points, then one
point per grid cell, the mean of the points in it (MATLAB's ``pcdownsample`` 'random' then
'gridAverage').

Grid averaging evens the density out (near surfaces are seen by many more pixels than far ones)
and smooths depth noise. The thesis first kept a random 5 % to save MATLAB's time; here every point
goes to the grid by default: a random draw changes from frame to frame which points fill a cell, so
consecutive scans of the same rock disagree by more than the depth noise (with 5 % the RGB-D +
odometer row was 0.275 m over ten seeds, with every point 0.204 m, docs/results.md), and averaging
the grid over the ~10 000 points a cloud keeps after the ROI costs about 4 ms more per
cloud (bench/pointcloud_to_scan.py).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class DownsampleConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    random_fraction: float = Field(1.0, gt=0, le=1, description="fraction of the points kept at random "
                                   "before the grid (1: all; the thesis's 0.05); at least one point is kept of "
                                   "a non-empty cloud")
    grid_cell_m: float = Field(0.05, ge=0, description="edge of the averaging grid's cubic cells, m "
                               "(0: no grid averaging)")
    seed: int = Field(0, description="seed of the random sampling: the same seed keeps the same points")


def random_sample(points: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """``ceil(fraction · N)`` points drawn without replacement, in their original order."""
    if fraction >= 1 or len(points) == 0:
        return points
    keep = rng.choice(len(points), math.ceil(fraction * len(points)), replace=False)
    return points[np.sort(keep)]


def grid_average(points: np.ndarray, cell_m: float) -> np.ndarray:
    """One point per occupied cubic cell of edge ``cell_m``: the mean of the points in it."""
    if cell_m <= 0 or len(points) == 0:
        return points
    cells = np.floor(points / cell_m).astype(np.int64)
    # One integer per cell, ordered as the cells' (x, y, z) rows would sort: np.unique over rows
    # (axis=0) cost 11–38 ms on a cloud's 10 000 points, over one key a tenth of that.
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    if float(span[0]) * float(span[1]) * float(span[2]) < 2.0 ** 62:
        key = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
        _, cell_of, counts = np.unique(key, return_inverse=True, return_counts=True)
    else:                       # cells too many to number in 64 bits (a vast cloud, tiny cells)
        _, cell_of, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, cell_of.ravel(), points)
    return (sums / counts[:, None]).astype(points.dtype)


def downsample(points: np.ndarray, cfg: DownsampleConfig, rng: np.random.Generator) -> np.ndarray:
    return grid_average(random_sample(points, cfg.random_fraction, rng), cfg.grid_cell_m)
