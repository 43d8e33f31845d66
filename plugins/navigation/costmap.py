"""The cost map's conventions, shared by the hazard map that writes it and the planner and navigator
that read it. It travels as an OccupancyGrid (Foxglove shows it as a Grid), one int8 per cell,
Nav2's costmap_2d scale squeezed into 0–100:

    -1          unknown: never seen (the planner gives it its own cost)
    0 … 98      traversable, the higher the closer to a hazard or the rougher the ground
    99          INSCRIBED: the rover's centre here puts its footprint on a lethal cell
    100         LETHAL: a rock or step higher than the rover climbs, or a slope steeper than it takes

Cells are row-major with row 0 at the origin's y (ROS's layout): cell (row, col) covers
x ∈ origin_x + [col, col + 1)·res and y ∈ origin_y + [row, row + 1)·res. The grid is axis-aligned
in its frame (no rotation in ``origin``), which keeps lookups a division.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sojourn.schemas import Header, OccupancyGrid, Pose, Vector3
from sojourn.schemas.nav import MapMetaData

UNKNOWN, INSCRIBED, LETHAL = -1, 99, 100
MAX_TRAVERSABLE = 98


@dataclass(frozen=True)
class GridGeometry:
    """An axis-aligned grid: ``width`` × ``height`` cells of ``resolution`` m, cell (0, 0)'s corner at
    (origin_x, origin_y)."""

    resolution: float
    width: int
    height: int
    origin_x: float
    origin_y: float

    @classmethod
    def centred(cls, cx: float, cy: float, size_m: float, resolution: float) -> "GridGeometry":
        """A square grid of ``size_m`` whose cell corners lie on multiples of the resolution, so that
        two grids of the same resolution share their cell boundaries."""
        n = int(math.ceil(size_m / resolution))
        ox = math.floor((cx - n * resolution / 2) / resolution) * resolution
        oy = math.floor((cy - n * resolution / 2) / resolution) * resolution
        return cls(resolution, n, n, ox, oy)

    @property
    def shape(self) -> tuple[int, int]:
        return self.height, self.width

    def to_cell(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) of the cells holding the points (may lie outside the grid)."""
        col = np.floor((np.asarray(x, dtype=np.float64) - self.origin_x) / self.resolution).astype(np.int64)
        row = np.floor((np.asarray(y, dtype=np.float64) - self.origin_y) / self.resolution).astype(np.int64)
        return row, col

    def to_point(self, row, col) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the cells' centres (rows and cols may be fractional)."""
        x = self.origin_x + (np.asarray(col, dtype=np.float64) + 0.5) * self.resolution
        y = self.origin_y + (np.asarray(row, dtype=np.float64) + 0.5) * self.resolution
        return x, y

    def contains(self, row, col) -> np.ndarray:
        row, col = np.asarray(row), np.asarray(col)
        return (row >= 0) & (row < self.height) & (col >= 0) & (col < self.width)

    def info(self) -> MapMetaData:
        return MapMetaData(resolution=self.resolution, width=self.width, height=self.height,
                           origin=Pose(position=Vector3(x=self.origin_x, y=self.origin_y)))

    @classmethod
    def from_info(cls, info: MapMetaData) -> "GridGeometry":
        q = info.origin.orientation
        if abs(q.yaw()) > 1e-6 or abs(q.x) > 1e-6 or abs(q.y) > 1e-6:
            raise ValueError("a cost map must be axis-aligned in its frame (its origin has a rotation)")
        return cls(info.resolution, info.width, info.height, info.origin.position.x, info.origin.position.y)


def to_occupancy(costs: np.ndarray, geometry: GridGeometry, header: Header) -> OccupancyGrid:
    return OccupancyGrid(header=header, info=geometry.info(), data=np.ascontiguousarray(costs, dtype=np.int8))


def from_occupancy(msg: OccupancyGrid) -> tuple[np.ndarray, GridGeometry]:
    """The costs (int8, H × W) and geometry of a cost map; ValueError if it breaks the conventions."""
    geometry = GridGeometry.from_info(msg.info)
    data = msg.data
    if data.size and (data.min() < UNKNOWN or data.max() > LETHAL):
        raise ValueError(f"cost map values must lie in [{UNKNOWN}, {LETHAL}], got [{data.min()}, {data.max()}]")
    return data, geometry
