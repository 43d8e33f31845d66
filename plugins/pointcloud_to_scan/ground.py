"""Stage 1: ground-plane removal by plane fitting (thesis §4.5.1).

A RANSAC plane fit with two constraints, as MATLAB's ``pcfitplane`` has them: a point is on the
plane when it is within ``max_distance_m`` of it, and a plane counts as ground only when its normal
is within ``max_angle_deg`` of the up vector (base_link's z). The angle bound lets the ground be
found when the rover is pitched or rolled against the terrain ahead (on or at the foot of a slope),
while a rock's steep face never passes for the ground.

Hypotheses are drawn from three random points and scored on a random subset of the cloud
(``score_points``), which keeps the cost independent of the resolution; the winner is refitted to
its inliers by least squares (the normal is the direction of least variance) and then removes its
inliers from the whole cloud. RANSAC: Fischler & Bolles, Comm. ACM 24(6), 1981.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

UP = np.array([0.0, 0.0, 1.0])


class GroundConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    enabled: bool = Field(True, description="remove the ground plane; off: every point goes on to the ROI")
    max_distance_m: float = Field(0.05, gt=0, description="a point within this distance of the plane is ground")
    max_angle_deg: float = Field(15.0, ge=0, le=90, description="largest angle between the plane's normal "
                                 "and the up vector (base_link z): how much pitch or roll against the "
                                 "terrain ahead is still ground")
    iterations: int = Field(200, ge=1, description="RANSAC plane hypotheses per cloud: finds the ground "
                            "with 99.9 % odds while it is a third of the points or more")
    score_points: int = Field(2000, ge=3, description="hypotheses are scored on this many random points "
                              "of the cloud (all of them when fewer)")
    seed: int = Field(0, description="seed of the hypothesis draws: the same seed gives the same planes")


@dataclass(frozen=True)
class Plane:
    """The plane n·p + d = 0 with a unit normal ``n`` pointing up (n_z > 0)."""

    normal: np.ndarray
    offset: float

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of each point (positive above the plane)."""
        return points @ self.normal.astype(points.dtype) + np.asarray(self.offset, points.dtype)

    def tilt_deg(self) -> float:
        return math.degrees(math.acos(min(1.0, float(self.normal @ UP))))


def fit_plane(points: np.ndarray) -> Plane | None:
    """Least-squares plane through ``points`` (N ≥ 3), oriented up; None if they are collinear."""
    centroid = points.mean(axis=0, dtype=np.float64)
    _, s, vt = np.linalg.svd(points.astype(np.float64) - centroid, full_matrices=False)
    if len(s) < 3 or s[1] < 1e-9:
        return None
    n = vt[2] if vt[2] @ UP >= 0 else -vt[2]
    return Plane(n, float(-n @ centroid))


def fit_ground(points: np.ndarray, cfg: GroundConfig, rng: np.random.Generator) -> Plane | None:
    """The ground plane of a cloud (N×3, base_link), or None when no plane near level has inliers."""
    if len(points) < 3:
        return None
    sample = points if len(points) <= cfg.score_points else points[rng.choice(len(points), cfg.score_points,
                                                                              replace=False)]
    sample = sample.astype(np.float64)
    a, b, c = (sample[rng.integers(0, len(sample), cfg.iterations)] for _ in range(3))
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    good = norms > 1e-9                       # three collinear points define no plane
    normals = normals[good] / norms[good, None]
    normals *= np.sign(normals[:, 2:3] + (normals[:, 2:3] == 0))   # orient up
    level = normals @ UP >= math.cos(math.radians(cfg.max_angle_deg))
    normals, a = normals[level], a[good][level]
    if not len(normals):
        return None
    offsets = -np.einsum("ij,ij->i", normals, a)
    # (sample, hypothesis) in float32: ten times cheaper than float64, and exact to µm within 20 m.
    inliers = np.abs(sample.astype(np.float32) @ normals.T.astype(np.float32) + offsets.astype(np.float32)) \
        < np.float32(cfg.max_distance_m)
    counts = inliers.sum(axis=0)
    best = int(np.argmax(counts))
    if counts[best] < 3:
        return None
    refined = fit_plane(sample[inliers[:, best]])
    # The refit may lean past the angle bound (or degenerate); the hypothesis itself satisfies it.
    if refined is None or refined.normal @ UP < math.cos(math.radians(cfg.max_angle_deg)):
        return Plane(normals[best], float(offsets[best]))
    return refined


def remove_ground(points: np.ndarray, cfg: GroundConfig, rng: np.random.Generator
                  ) -> tuple[np.ndarray, Plane | None]:
    """The points off the ground plane (all of them when there is none or the stage is off)."""
    plane = fit_ground(points, cfg, rng) if cfg.enabled else None
    if plane is None:
        return points, None
    return points[np.abs(plane.distance(points)) >= cfg.max_distance_m], plane
