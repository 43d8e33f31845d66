"""Point-to-line refinement of a scan's pose against a submap's own points.

Why, beside the grid's Gauss–Newton (matching.refine): a probability grid's ridge sits where the
evidence is, and a wall seen from one side has its free side observed (cells a beam crossed once,
p ≈ 0.45) and its far side unknown (read as the floor, 0.12). Blurred for a gradient, the ridge
leans towards the free side, so a scan matched against it comes short of where it is: about 6 cm
against a one-scan submap and 0.7 cm against a 25-scan one on the office floor of
tests/planar_world.py, in the direction of travel, every match; built into the submap, each short
match moves the next one, and along a corridor (where little else pins the travel) the map comes
out shorter and, where the lean differs from side to side, turned. The returns themselves carry no
such lean: the points of a wall scatter about it by the range noise alone. Matching each point to
the line through its neighbours in the submap (point-to-line ICP, Censi 2008's PL-ICP cost with
fixed associations per iteration) measures the pose from the wall's returns, not from its free
side: on the same probe the heading bias falls from 0.03° to 0.002° against a 25-scan submap.

The pose is the minimum of::

    Σ ρ(nᵢ · (T·pᵢ − cᵢ) / σ)² / N  +  w_t² ‖t − t₀‖²  +  w_r² (θ − θ₀)²

over the scan's points pᵢ associated with the nearest submap point within ``max_distance`` whose
neighbourhood is a line (normal nᵢ, centroid cᵢ), ρ a Huber loss at ``huber`` σ, σ the returns'
scatter (``point_sigma``), the pull (w_t, w_r) the grid's refinement's weights towards the same
prior — against a scan term in σ units, stiffer than the grid's where a wall pins the pose, so the
same weights pull relatively less here. Iterated Gauss–Newton, the associations renewed at each step.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field
from scipy.spatial import cKDTree

from sojourn.core.params import Settings


class LineMatchConfig(Settings):
    neighbours: int = Field(6, ge=3, description="submap points a line is fitted through")
    neighbourhood: float = Field(0.25, gt=0, description="m: the neighbours must lie within this of the point")
    max_flatness: float = Field(0.25, gt=0, description="a neighbourhood is a line when its spread across is "
                                "below this fraction of its spread along (ratio of the PCA's σ)")
    max_distance: float = Field(0.2, gt=0, description="m: a scan point farther than this from every submap "
                                "point is not matched (an outlier, or a part of the world the submap has not seen)")
    point_sigma: float = Field(0.02, gt=0, description="m: the returns' scatter about a surface (range noise and "
                               "the surface's own roughness), the unit of the residuals")
    huber: float = Field(2.0, gt=0, description="residuals beyond this many σ pull with a bounded force")
    voxel: float = Field(0.025, gt=0, description="m: the submap's points are kept one per cell of this size "
                         "(their mean), so a line's neighbours span a few cm, not one return's repeats")
    iterations: int = Field(15, ge=1, description="Gauss–Newton steps at most")
    min_matched: float = Field(0.2, ge=0, le=1, description="fraction of the scan's points that must match a line: "
                               "fewer (rocks, rough ground, a place the submap saw from elsewhere) and the grid's "
                               "refinement stands. Low, because a scan nearing a corridor's end or a corner sees "
                               "mostly what its submap has not: on the office loop 14–45 % of its points meet a "
                               "line there, and the points that do are the walls that pin the heading. At 0.5 the "
                               "grid's refinement (σθ ≈ 1°, its heading the odometry's) took those scans and the "
                               "chain turned by up to 0.8° at a corner; 0.1–0.25 give the same result to 2 mm "
                               "(bench/slam_bending.py)")
    max_shift: float = Field(0.10, gt=0, description="m: the lines decide the last centimetres; a line match this "
                             "far from the grid's is a different optimum (a wrong association), and the grid's stands")
    max_turn: float = Field(0.035, gt=0, description="rad (2°): … and this much in heading")
    min_sigma_xy: float = Field(0.005, gt=0, description="floor of a line match's σ in x and y, m: lower than the "
                                "grid's (local.min_sigma_xy), as a wall's returns pin it to the range noise over "
                                "hundreds of points, not to a cell")
    min_sigma_theta: float = Field(0.001, gt=0, description="floor of a line match's σ in θ, rad (0.06°): long "
                                   "walls pin the heading to a few thousandths of a degree; the floor keeps a "
                                   "chain of hundreds of matches from being trusted beyond the walls' own straightness")


class LineMap:
    """A submap's returns (local frame), each with the line through its neighbours, for lookups.

    A line is fitted only when a scan point first meets its submap point: a scan meets a few hundred
    of a submap's thousands, and the submap changes with every scan inserted, so fitting them all
    at each rebuild was most of a line match's time (bench/slam.py, indoor.yaml)."""

    def __init__(self, points: np.ndarray, config: LineMatchConfig):
        self.config = config
        self.points = points
        self.usable = np.zeros(len(points), bool)
        self.normal = np.zeros((len(points), 2))
        self.centre = points.copy()
        self._fitted = np.zeros(len(points), bool)
        self.tree = cKDTree(points) if len(points) >= config.neighbours else None

    def _fit(self, idx: np.ndarray) -> None:
        """The lines through the neighbours of the submap points ``idx`` not fitted yet."""
        idx = np.unique(idx[~self._fitted[idx]])
        if len(idx) == 0:
            return
        c = self.config
        d, near_idx = self.tree.query(self.points[idx], k=c.neighbours, distance_upper_bound=c.neighbourhood)
        full = np.isfinite(d).all(axis=1)
        near = self.points[np.where(full[:, None], near_idx, 0)]
        centre = near.mean(axis=1)
        spread = near - centre[:, None]
        cov = np.einsum("nki,nkj->nij", spread, spread) / c.neighbours
        w, v = np.linalg.eigh(cov)                    # ascending: v[..., 0] is across the line
        self.centre[idx] = centre
        self.normal[idx] = v[:, :, 0]
        self.usable[idx] = full & (w[:, 0] <= c.max_flatness ** 2 * np.maximum(w[:, 1], 1e-12))
        self._fitted[idx] = True

    def associate(self, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For scan points in the submap's frame: the mask of those matched, and their lines' index."""
        if self.tree is None or len(world) == 0:
            return np.zeros(len(world), bool), np.zeros(0, np.int64)
        d, j = self.tree.query(world, k=1, distance_upper_bound=self.config.max_distance)
        matched = np.isfinite(d)
        self._fit(j[matched])
        matched[matched] &= self.usable[j[matched]]
        return matched, j[matched]


def refine_to_lines(lines: LineMap, points: np.ndarray, start: np.ndarray, prior: np.ndarray,
                    translation_weight: float, rotation_weight: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The pose minimising the cost in the module docstring from ``start``, with the scan term's
    Jacobian and residuals at it (in m, for the covariance); None when too few points match or the
    optimum lies beyond ``max_shift`` / ``max_turn`` of ``start`` (the caller's answer stands)."""
    c = lines.config
    pose = start.astype(float).copy()
    weights = np.diag([translation_weight, translation_weight, rotation_weight]) ** 2
    jac = residual = None
    for _ in range(c.iterations):
        cs, sn = math.cos(pose[2]), math.sin(pose[2])
        world = points @ np.array([[cs, sn], [-sn, cs]]) + pose[:2]
        matched, j = lines.associate(world)
        if matched.sum() < max(3, c.min_matched * len(points)):
            return None
        n, q = lines.normal[j], world[matched]
        residual = np.einsum("ij,ij->i", n, q - lines.centre[j])
        arm = q - pose[:2]
        jac = np.column_stack([n[:, 0], n[:, 1], -n[:, 0] * arm[:, 1] + n[:, 1] * arm[:, 0]])
        a = np.abs(residual) / c.point_sigma
        robust = np.where(a <= c.huber, 1.0, c.huber / np.maximum(a, 1e-12))
        scale = robust / (c.point_sigma ** 2 * len(residual))
        dprior = np.array([pose[0] - prior[0], pose[1] - prior[1], math.remainder(pose[2] - prior[2], math.tau)])
        h = (jac * scale[:, None]).T @ jac + weights
        g = (jac * scale[:, None]).T @ residual + weights @ dprior
        try:
            step = -np.linalg.solve(h + 1e-12 * np.eye(3), g)
        except np.linalg.LinAlgError:
            return None
        pose += step
        if np.abs(step).max() < 1e-6:
            break
    moved = pose - start
    if math.hypot(moved[0], moved[1]) > c.max_shift or abs(math.remainder(moved[2], math.tau)) > c.max_turn:
        return None
    return pose, jac, residual
