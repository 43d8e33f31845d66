"""Global SLAM's pose graph (gtsam): one Pose2 node per scan, factors between consecutive scans
from the scan matcher and the odometry, and loop-closure factors under a robust loss.

Solved incrementally with iSAM2 (Kaess et al. 2012), so a new scan costs little and a loop
closure re-solves only the part of the graph it touches. A loop closure goes through a Cauchy
loss: a wrong match, which disagrees with everything else, pulls with a bounded force instead of
wrecking the map; a closure that is still far off after solving is also removed (see ``Slam2D``).
"""

from __future__ import annotations

import math

import gtsam
import numpy as np
from pydantic import Field

from sojourn.core.params import Settings


class PoseGraphConfig(Settings):
    odometry_translation_sigma: float = Field(0.10, gt=0, description="σ of the odometry's distance, as a "
                                              "fraction of the distance between scans")
    odometry_rotation_sigma: float = Field(0.10, gt=0, description="σ of the odometry's heading change, as a "
                                           "fraction of the turn between scans")
    odometry_drift_sigma: float = Field(0.02, gt=0, description="σ of heading per m driven, rad/m")
    odometry_min_sigma: float = Field(0.01, gt=0, description="σ floor of an odometry step in x, y (m) and θ (rad)")
    odometry_beside_matches: bool = Field(False, description="put the odometry's factor between matched scans too, "
                                          "beside the match's (Cartographer's odometry constraints): for an odometry "
                                          "whose errors over a step are small and do not add up in one direction, as a "
                                          "visual odometry's (plugins/slam/visual_odometry.yaml). Off by default: a "
                                          "wheel odometry's heading drifts with its slip, and the match alone is better")
    loop_loss_scale: float = Field(1.0, gt=0, description="Cauchy loss scale of loop closures, in σ: residuals "
                                   "beyond it pull less and less")
    relinearize_threshold: float = Field(0.01, gt=0, description="iSAM2: relinearise a variable that moved this much")


def pose2(p: np.ndarray) -> gtsam.Pose2:
    return gtsam.Pose2(float(p[0]), float(p[1]), float(p[2]))


def array(p: gtsam.Pose2) -> np.ndarray:
    return np.array([p.x(), p.y(), p.theta()])


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The pose of b in a's frame."""
    return array(pose2(a).between(pose2(b)))


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return array(pose2(a).compose(pose2(b)))


class PoseGraph:
    def __init__(self, config: PoseGraphConfig):
        self.config = config
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(config.relinearize_threshold)
        params.relinearizeSkip = 1
        self.isam = gtsam.ISAM2(params)
        self.estimate = gtsam.Values()
        self.size = 0
        self.loops: list[tuple[int, int, int]] = []   # (from node, to node, factor index)
        self._loop_measured = np.zeros((0, 3))        # each loop's relative pose, as the factor holds it
        self._loop_sqrt_info = np.zeros((0, 3, 3))    # … and its noise's square-root information R
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._poses = np.zeros((0, 3))
        self._stale = False

    def odometry_covariance(self, delta: np.ndarray) -> np.ndarray:
        c = self.config
        d, turn = math.hypot(delta[0], delta[1]), abs(delta[2])
        s_xy = max(c.odometry_translation_sigma * d, c.odometry_min_sigma)
        s_th = max(c.odometry_rotation_sigma * turn + c.odometry_drift_sigma * d, c.odometry_min_sigma)
        return np.diag([s_xy ** 2, s_xy ** 2, s_th ** 2])

    def add_node(self, initial: np.ndarray) -> int:
        """A new node at ``initial`` (x, y, θ); the first one is anchored there."""
        i = self.size
        self.size += 1
        self._pending_values.insert(i, pose2(initial))
        if i == 0:
            noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([1e-4, 1e-4, 1e-5]))
            self._pending.add(gtsam.PriorFactorPose2(0, pose2(initial), noise))
        return i

    def add_between(self, a: int, b: int, relative: np.ndarray, covariance: np.ndarray) -> None:
        noise = gtsam.noiseModel.Gaussian.Covariance(covariance)
        self._pending.add(gtsam.BetweenFactorPose2(a, b, pose2(relative), noise))

    def add_loop(self, a: int, b: int, relative: np.ndarray, covariance: np.ndarray) -> None:
        gaussian = gtsam.noiseModel.Gaussian.Covariance(covariance)
        robust = gtsam.noiseModel.Robust.Create(
            gtsam.noiseModel.mEstimator.Cauchy.Create(self.config.loop_loss_scale), gaussian)
        measured = pose2(relative)
        self._pending.add(gtsam.BetweenFactorPose2(a, b, measured, robust))
        self.loops.append((a, b, -1))
        self._loop_measured = np.vstack([self._loop_measured, array(measured)])
        self._loop_sqrt_info = np.concatenate([self._loop_sqrt_info, gaussian.R()[None]])

    def remove_loop(self, k: int) -> None:
        a, b, index = self.loops.pop(k)
        self._loop_measured = np.delete(self._loop_measured, k, axis=0)
        self._loop_sqrt_info = np.delete(self._loop_sqrt_info, k, axis=0)
        self.isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), [index])
        self._refresh()

    def loop_error(self, k: int) -> float:
        """Whitened error (in σ, before the robust loss) of loop closure ``k`` at the estimate."""
        if self._stale:
            self._refresh()
        return _whitened_norm(self.isam.getFactorsUnsafe().at(self.loops[k][2]), self.estimate)

    def loop_errors(self, upto: int | None = None) -> np.ndarray:
        """``loop_error`` of the first ``upto`` loops (all by default) at once, from the poses:
        the between-factor's error Logmap(measured⁻¹ · a⁻¹ b) whitened by its R. Checking every
        closure after each solve one factor at a time through gtsam cost a tenth of a long run."""
        if self._stale:
            self._refresh()
        n = len(self.loops) if upto is None else upto
        if n == 0:
            return np.zeros(0)
        ends = np.array([(a, b) for a, b, _ in self.loops[:n]])
        pa, pb = self._poses[ends[:, 0]], self._poses[ends[:, 1]]
        rel = _between(pa, pb)
        error = _logmap(_between(self._loop_measured[:n], rel))
        return np.linalg.norm(np.einsum("nij,nj->ni", self._loop_sqrt_info[:n], error), axis=1)

    def update(self, extra_iterations: int = 0) -> None:
        """Solve with what was added since the last call (and iterate more after a loop closure)."""
        result = self.isam.update(self._pending, self._pending_values)
        new_indices = list(result.getNewFactorsIndices())
        # The loops added since the last update are the last ones among the new factors.
        pending_loops = [k for k, (_, _, idx) in enumerate(self.loops) if idx < 0]
        for k, idx in zip(pending_loops, new_indices[len(new_indices) - len(pending_loops):]):
            a, b, _ = self.loops[k]
            self.loops[k] = (a, b, idx)
        for _ in range(extra_iterations):
            self.isam.update()
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        # Reading the whole estimate costs O(nodes): after a loop closure, when everything may have
        # moved; otherwise only the newest node, and the others are read when asked for all.
        if extra_iterations:
            self._refresh()
        elif self.size:
            newest = self.size - 1
            pose = array(self.isam.calculateEstimatePose2(newest))
            if len(self._poses) == newest:
                self._poses = np.vstack([self._poses, pose])
            else:
                self._poses[newest] = pose
            self._stale = True

    def _refresh(self) -> None:
        self.estimate = self.isam.calculateEstimate()
        self._poses = np.asarray(gtsam.utilities.extractPose2(self.estimate)).reshape(-1, 3)
        self._stale = False

    def marginal_covariance(self, i: int) -> np.ndarray:
        """3×3 covariance of node i's (x, y, θ) in its own frame; zeros before the first node."""
        if i < 0 or i >= self.size:
            return np.zeros((3, 3))
        try:
            return np.asarray(self.isam.marginalCovariance(i))
        except RuntimeError:
            return np.zeros((3, 3))

    def pose(self, i: int) -> np.ndarray:
        """Node i's pose: exact for the newest node and after a loop closure; for older nodes
        since, as of then (iSAM2 moves them by little more than its relinearisation threshold)."""
        return self._poses[i].copy()

    def poses(self, exact: bool = False) -> np.ndarray:
        """All nodes' poses (N×3); ``exact`` reads the whole current estimate (O(N))."""
        if exact and self._stale:
            self._refresh()
        return self._poses.copy()


def _between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise: the pose of b in a's frame (N×3), as Pose2.between."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    dc = c * np.cos(b[:, 2]) + s * np.sin(b[:, 2])
    ds = c * np.sin(b[:, 2]) - s * np.cos(b[:, 2])
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, np.arctan2(ds, dc)])


def _logmap(d: np.ndarray) -> np.ndarray:
    """Row-wise SE(2) logarithm (x, y, θ) → (v_x, v_y, θ), as Pose2.Logmap."""
    w = d[:, 2]
    small = np.abs(w) < 1e-10
    ws = np.where(small, 1.0, w)
    c1, s = np.cos(ws) - 1.0, np.sin(ws)
    k = ws / (c1 * c1 + s * s)
    vx = (s * d[:, 0] - c1 * d[:, 1]) * k
    vy = (c1 * d[:, 0] + s * d[:, 1]) * k
    return np.column_stack([np.where(small, d[:, 0], vx), np.where(small, d[:, 1], vy), w])


def _whitened_norm(factor, values: gtsam.Values) -> float:
    """‖whitened residual‖ of a (possibly robust) Gaussian between-factor."""
    noise = factor.noiseModel()
    error = factor.unwhitenedError(values)
    gaussian = noise.noise() if hasattr(noise, "noise") else noise
    return float(np.linalg.norm(gaussian.whiten(error)))
