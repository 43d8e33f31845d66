"""An occupancy map to draw trajectories over: the last OccupancyGrid on a recording's key, or a
map_server map (a YAML file naming a PGM image, read by sojourn.plugins.slam.mapfile).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from sojourn.plugins.slam.mapfile import MapError, read_map

__all__ = ["GridMap", "MapError"]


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
        cells, resolution, origin = read_map(path)
        return cls(cells, resolution, origin)
