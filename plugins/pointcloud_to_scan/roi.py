"""Stage 2: the region of interest, an axis-aligned box in base_link (thesis §4.5.2, Table 4.1).

The defaults are the thesis's: 0–20 m ahead, ±20 m to the sides, 0.05–0.5 m up. base_link is at
the wheel centres, 6.5 cm above the ground under the rover, so the default height band is about
0.12–0.57 m above that ground: what stands taller than the wheels' reach and lower than the rover.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator


class RoiConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    x: tuple[float, float] = Field((0.0, 20.0), description="[min, max] ahead, m (base_link x)")
    y: tuple[float, float] = Field((-20.0, 20.0), description="[min, max] to the left, m (base_link y)")
    z: tuple[float, float] = Field((0.05, 0.5), description="[min, max] up, m (base_link z)")

    @model_validator(mode="after")
    def _ordered(self) -> "RoiConfig":
        for axis in ("x", "y", "z"):
            lo, hi = getattr(self, axis)
            if not lo < hi:
                raise ValueError(f"roi.{axis}: the lower bound {lo} is not below the upper bound {hi}")
        return self


def crop(points: np.ndarray, cfg: RoiConfig) -> np.ndarray:
    """The points inside the box (bounds included)."""
    lo = np.array([cfg.x[0], cfg.y[0], cfg.z[0]], dtype=points.dtype)
    hi = np.array([cfg.x[1], cfg.y[1], cfg.z[1]], dtype=points.dtype)
    return points[((points >= lo) & (points <= hi)).all(axis=1)]
