"""Scan matching against a probability grid: where does a scan fit best?

Three matchers, after Hess et al. (2016) and Olson (2009):

- ``correlative_search``: exhaustive search of a small window around the prior (local SLAM's
  first step, which recovers from a prior that is off by more than the refinement's basin);
- ``refine``: Gauss–Newton on a smoothed, bilinearly interpolated grid with a pull towards the
  prior (the non-linear refinement of Hess et al. §IV-B); it also gives the covariance;
- ``BranchAndBound``: a search of a large window (loop closure, Hess et al. §V) that is exact
  for the score below, on max-pooled grids that bound the score of a whole block of poses.

The score of a pose is the mean, over the scan's points, of the occupancy probability of the cell
each point falls in, where unobserved cells count as ``GridConfig.min_probability``: about 0.1
when nothing agrees, up to 0.97 when every point lies on a cell that is surely occupied. Good
matches on a well-built submap score 0.55–0.8. It does not depend on the number of points, so the
same threshold serves a 1000-beam LiDAR, a sparse RGB-D scan and a 180-beam indoor log.
Poses are (x, y, θ) numpy arrays in the grid's frame; points are N×2 in the scan's own frame.
"""

from __future__ import annotations

import math
from typing import Literal

import cv2
import numpy as np
from numba import njit
from pydantic import Field

from sojourn.core.params import Settings

from sojourn.plugins.slam.grid import ProbabilityGrid
from sojourn.plugins.slam.lines import LineMatchConfig


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def transform(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ rotation(pose[2]).T + pose[:2]


class MatchField:
    """A finished view of a grid for matching: probabilities with unknown counted as free, a
    blurred copy for the Gauss–Newton refinement, and both padded so lookups never fall out."""

    def __init__(self, grid: ProbabilityGrid, blur_sigma_cells: float, pad: int = 24):
        p = grid.probability().astype(np.float32)
        floor = np.float32(grid.config.min_probability)
        p[~grid.known] = floor
        self.floor, self.res, self.pad = float(floor), grid.res, pad
        self.origin = grid.origin - pad * grid.res
        self.p = np.pad(p, pad, constant_values=floor)
        self.smooth = cv2.GaussianBlur(self.p, (0, 0), blur_sigma_cells) if blur_sigma_cells > 0 else self.p

    def cells(self, xy: np.ndarray) -> np.ndarray:
        return np.floor((xy[:, ::-1] - self.origin[::-1]) / self.res).astype(np.int64)

    def score(self, xy: np.ndarray) -> float:
        """Mean probability at the points (world): the score documented above."""
        if len(xy) == 0:
            return self.floor
        rc = self.cells(xy)
        h, w = self.p.shape
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        values = np.full(len(xy), self.floor, np.float32)
        values[inside] = self.p[rc[inside, 0], rc[inside, 1]]
        return float(values.mean())

    def interpolate(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear value of the smoothed field at the points, and its gradient (N×2, per m)."""
        h, w = self.smooth.shape
        u = (xy[:, 0] - self.origin[0]) / self.res - 0.5      # cell centres sit at +0.5
        v = (xy[:, 1] - self.origin[1]) / self.res - 0.5
        c0 = np.clip(np.floor(u).astype(np.int64), 0, w - 2)
        r0 = np.clip(np.floor(v).astype(np.int64), 0, h - 2)
        fu, fv = np.clip(u - c0, 0, 1), np.clip(v - r0, 0, 1)
        f = self.smooth
        f00, f01, f10, f11 = f[r0, c0], f[r0, c0 + 1], f[r0 + 1, c0], f[r0 + 1, c0 + 1]
        value = (1 - fu) * (1 - fv) * f00 + fu * (1 - fv) * f01 + (1 - fu) * fv * f10 + fu * fv * f11
        du = (1 - fv) * (f01 - f00) + fv * (f11 - f10)
        dv = (1 - fu) * (f10 - f00) + fu * (f11 - f01)
        return value, np.column_stack([du, dv]) / self.res


# -- local: correlative search and refinement ---------------------------------------------------

class LocalMatchConfig(Settings):
    linear_window: float = Field(0.15, ge=0, description="correlative search: ± m around the prior in x and y "
                                 "(0 skips the search: refinement only)")
    angular_window: float = Field(math.radians(8), ge=0, description="correlative search: ± rad around the prior")
    angular_step: float = Field(math.radians(0.5), gt=0, description="correlative search: rad between angles")
    search_points: int = Field(300, ge=10, description="correlative search: at most this many of the scan's points")
    prior_distance_weight: float = Field(0.1, ge=0, description="correlative search: score lost per m away from "
                                         "the prior, so a flat field keeps the prior")
    blur_sigma: float = Field(1.0, ge=0, description="Gaussian blur of the grid for refinement, in cells: widens "
                              "the basin of the Gauss–Newton refinement")
    translation_weight: float = Field(2.0, ge=0, description="refinement: pull towards the prior per m "
                                      "(relative to the scan's mean residual)")
    rotation_weight: float = Field(2.0, ge=0, description="refinement: pull towards the prior per rad")
    refine_towards: Literal["search", "odometry"] = Field(
        "search", description="what the refinement's weights pull towards: the correlative search's pose (the "
        "odometry then counts only through the search's penalty), or the odometry's prediction (Cartographer's "
        "way with an IMU: an odometry whose heading comes from a gyro is better than a match in a sparse field)")
    iterations: int = Field(10, ge=1, description="Gauss–Newton iterations at most")
    refine_with: Literal["grid", "lines"] = Field(
        "grid", description="what the refinement matches the scan to: the submap's blurred probability grid, or "
        "the grid and then the lines through the submap's own returns (lines.py: no lean towards a wall's observed "
        "side; for buildings: plugins/slam/indoor.yaml). The grid alone by default: among rocks few returns lie on "
        "lines, and the figure-eight's LiDAR rows came out about 1 cm worse on each of five seeds with the few line "
        "matches its first scans make")
    lines: LineMatchConfig = Field(default_factory=LineMatchConfig, description="refine_with: lines")
    min_sigma_xy: float = Field(0.02, gt=0, description="floor of the match's σ in x and y, m")
    min_sigma_theta: float = Field(math.radians(0.5), gt=0, description="floor of the match's σ in θ, rad")


def correlative_search(field: MatchField, points: np.ndarray, prior: np.ndarray, config: LocalMatchConfig,
                       scale: float = 1.0) -> tuple[np.ndarray, float]:
    """Best (pose, score) over a grid of poses around ``prior`` (window × ``scale``), the step one
    cell in translation; ties and flat fields favour the prior."""
    c = config
    steps = int(round(c.linear_window * scale / field.res))
    offsets = np.arange(-steps, steps + 1) * field.res
    n_ang = int(round(c.angular_window * scale / c.angular_step))
    angles = prior[2] + np.arange(-n_ang, n_ang + 1) * c.angular_step
    dx, dy = np.meshgrid(offsets, offsets, indexing="ij")
    dx, dy = dx.ravel(), dy.ravel()
    penalty = c.prior_distance_weight * (np.hypot(dx, dy) + 0.1 * np.abs(angles[:, None] - prior[2]))
    h, w = field.smooth.shape
    shift = (np.rint(dy / field.res) * w + np.rint(dx / field.res)).astype(np.int64)
    flat = field.smooth.ravel()
    scores = np.empty((len(angles), len(shift)))
    for k, a in enumerate(angles):
        rc = field.cells(transform(np.array([prior[0], prior[1], a]), points))
        # Points whose shifted cells could leave the grid read the floor (the field's border is
        # `pad` cells of floor, wider than any window the SLAM asks for).
        inside = (rc[:, 0] >= steps) & (rc[:, 0] < h - steps) & (rc[:, 1] >= steps) & (rc[:, 1] < w - steps)
        idx = rc[inside, 0] * w + rc[inside, 1]
        scores[k] = (flat[idx[None, :] + shift[:, None]].sum(axis=1) + (~inside).sum() * field.floor) / len(points)
    scores -= penalty
    a, i = np.unravel_index(int(np.argmax(scores)), scores.shape)
    best, best_score = np.array([prior[0] + dx[i], prior[1] + dy[i], angles[a]]), float(scores[a, i])
    return best, best_score


def refine(field: MatchField, points: np.ndarray, start: np.ndarray, prior: np.ndarray,
           config: LocalMatchConfig) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Newton (Levenberg-damped) minimum of Σ(1 − M(T·p))²/N + w_t²‖t − t₀‖² + w_r²(θ − θ₀)²,
    from ``start``; returns the pose and its 3×3 covariance (from the scan term's information,
    floored by the config's σ)."""
    c = config
    pose = start.astype(float).copy()
    n = max(len(points), 1)
    lam = 1e-3
    jac_scan = np.zeros((0, 3))
    residual_scan = np.zeros(0)

    def cost_terms(pose: np.ndarray):
        world = transform(pose, points)
        value, grad = field.interpolate(world)
        r = (1.0 - value) / math.sqrt(n)
        # d(world)/dθ = R'(θ)·p = [-y_w', x_w'] with the points rotated but not translated
        rot = world - pose[:2]
        dtheta = -grad[:, 0] * rot[:, 1] + grad[:, 1] * rot[:, 0]
        jac = -np.column_stack([grad[:, 0], grad[:, 1], dtheta]) / math.sqrt(n)
        rp = np.array([c.translation_weight * (pose[0] - prior[0]), c.translation_weight * (pose[1] - prior[1]),
                       c.rotation_weight * _wrap(pose[2] - prior[2])])
        jp = np.diag([c.translation_weight, c.translation_weight, c.rotation_weight])
        return r, jac, rp, jp

    r, jac, rp, jp = cost_terms(pose)
    cost = float(r @ r + rp @ rp)
    for _ in range(c.iterations):
        h = jac.T @ jac + jp.T @ jp
        g = jac.T @ r + jp.T @ rp
        try:
            step = -np.linalg.solve(h + lam * np.diag(np.diag(h) + 1e-9), g)
        except np.linalg.LinAlgError:
            break
        candidate = pose + step
        r2, jac2, rp2, jp2 = cost_terms(candidate)
        cost2 = float(r2 @ r2 + rp2 @ rp2)
        if cost2 < cost:
            pose, r, jac, rp, jp, cost = candidate, r2, jac2, rp2, jp2, cost2
            lam = max(lam / 10, 1e-7)
            if np.abs(step).max() < 1e-5:
                break
        else:
            lam *= 10
    jac_scan, residual_scan = jac * math.sqrt(n), r * math.sqrt(n)
    return pose, point_covariance(jac_scan, residual_scan, c.min_sigma_xy, c.min_sigma_theta)


#: σ of a match that pins nothing (x, y in m, θ in rad).
_MAX_SIGMA = np.array([1.0, 1.0, 0.3])


def point_covariance(jac: np.ndarray, residual: np.ndarray, min_sigma_xy: float, min_sigma_theta: float
                     ) -> np.ndarray:
    """σ² · (JᵀJ)⁻¹ of a scan term with one residual per point (the grid's or the lines'): large
    along directions the scan cannot pin (a corridor), bounded below by the floors' σ."""
    n = len(residual)
    floor = np.diag([min_sigma_xy ** 2, min_sigma_xy ** 2, min_sigma_theta ** 2])
    if n <= 3:
        return np.diag(_MAX_SIGMA ** 2)
    sigma2 = max(float(residual @ residual) / (n - 3), 1e-6)
    info = jac.T @ jac
    try:
        cov = sigma2 * np.linalg.inv(info + 1e-9 * np.eye(3))
    except np.linalg.LinAlgError:
        return np.diag(_MAX_SIGMA ** 2)
    return _bounded(0.5 * (cov + cov.T) + floor, floor)


def _bounded(cov: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """``cov`` with its principal σ kept between the floor's and _MAX_SIGMA's, in units scaled by
    _MAX_SIGMA (x, y in m against θ in rad): a scan that pins nothing is trusted no less than that,
    and one that pins a direction no more than the floor. Bounding the eigenvalues, not the
    diagonal, keeps the matrix well conditioned: a match among one or two rocks trades heading
    for position (x and θ nearly fully correlated), and a diagonal cap kept that correlation, a
    near-singular covariance whose information the pose graph's solver could not factor."""
    unit = np.diag(1.0 / _MAX_SIGMA)
    w, v = np.linalg.eigh(unit @ cov @ unit)
    lo = float(np.min(np.diag(unit @ floor @ unit)))
    w = np.clip(w, lo, 1.0)
    scaled = (v * w) @ v.T
    back = np.diag(_MAX_SIGMA)
    return back @ scaled @ back


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def response_spread(field: MatchField, points: np.ndarray, pose: np.ndarray, radius: float,
                    keep: float = 0.9) -> float:
    """How far, in m, the score stays near its peak around ``pose``: the largest standard deviation
    of the translations (within ± ``radius``, at ``pose``'s angle) that score at least ``keep`` × the
    best, weighted by score. A distinct match gives about a cell; a scan that slides along a
    corridor or a wall gives a good fraction of the radius (the response covariance of Olson
    2009 and Karto's loop_match_maximum_variance, as one number)."""
    steps = int(round(radius / field.res))
    offsets = np.arange(-steps, steps + 1)
    dr, dc = (g.ravel() for g in np.meshgrid(offsets, offsets, indexing="ij"))
    cells = field.cells(transform(pose, points))
    h, w = field.p.shape
    r = np.clip(cells[None, :, 0] + dr[:, None], 0, h - 1)
    c = np.clip(cells[None, :, 1] + dc[:, None], 0, w - 1)
    scores = field.p[r, c].mean(axis=1)
    near = scores >= keep * scores.max()
    weights = scores[near]
    xy = np.column_stack([dc[near], dr[near]]) * field.res
    mean = weights @ xy / weights.sum()
    d = xy - mean
    cov = (weights[:, None] * d).T @ d / weights.sum()
    return float(math.sqrt(max(np.linalg.eigvalsh(cov).max(), 0.0)))


# -- global: branch and bound --------------------------------------------------------------------

class BranchAndBound:
    """Exact best pose within a window, by the score of this module, or None below ``min_score``.

    Level h of the precomputation holds, per cell, the maximum probability over the 2^h × 2^h
    block of cells starting there; the mean of those maxima over a scan's points bounds the score
    of every translation in the block, so whole blocks are discarded at once (Hess et al. §V-B).
    Probabilities are kept in bytes (1/255 steps: the bound stays exact on them) on grids padded
    with the floor wide enough that a point's shifted cells never leave them.
    """

    def __init__(self, field: MatchField, depth: int, window_cells: int):
        self.field, self.depth, self.window_cells = field, depth, window_cells
        self.margin = window_cells + (1 << (depth - 1))
        self.pad = 2 * self.margin
        self.floor = int(round(field.floor * 255))
        base = np.pad(np.rint(field.p * 255).astype(np.uint8), self.pad, constant_values=self.floor)
        self.origin = field.origin - self.pad * field.res
        self.shape = base.shape
        levels = [base]
        for h in range(1, depth):
            prev, k = levels[-1], 1 << (h - 1)
            pad = np.pad(prev, ((0, k), (0, k)), constant_values=self.floor)
            m = np.maximum(pad[:-k, :], pad[k:, :])
            levels.append(np.maximum(m[:, :-k], m[:, k:]))
        self.levels = np.stack([lvl.ravel() for lvl in levels])

    def search(self, points: np.ndarray, center: np.ndarray, linear_window: float, angular_window: float,
               min_score: float) -> tuple[np.ndarray, float] | None:
        f = self.field
        if len(points) == 0:
            return None
        w_cells = min(int(math.ceil(linear_window / f.res)), self.window_cells)
        reach = float(np.hypot(points[:, 0], points[:, 1]).max())
        # Angular step: the farthest point moves by about one cell (Hess et al. eq. 7).
        step = math.acos(max(-1.0, 1 - (f.res ** 2) / (2 * max(reach, f.res) ** 2)))
        n_ang = int(math.ceil(angular_window / step))
        angles = center[2] + np.arange(-n_ang, n_ang + 1) * step
        # Compiled without the GIL: a search on the loop-closure thread runs beside the scans.
        a, dr, dc, score = _branch_and_bound(
            self.levels, self.shape[1], self.shape[0], float(self.origin[0]), float(self.origin[1]), f.res,
            self.margin, np.ascontiguousarray(points, dtype=np.float64), float(center[0]), float(center[1]),
            angles, w_cells, self.depth, self.floor, float(min_score))
        if a < 0:
            return None
        # An optimum on the window's edge is no optimum: the score still rises outside, where
        # nothing was searched (typically a corridor the scan slides along).
        if max(abs(dr), abs(dc)) >= w_cells or a in (0, len(angles) - 1):
            return None
        pose = np.array([center[0] + dc * f.res, center[1] + dr * f.res, angles[a]])
        return pose, score


@njit(cache=True, nogil=True)
def _branch_and_bound(levels, width, height, origin_x, origin_y, res, margin, points, cx, cy, angles, w_cells,
                      depth, floor, min_score):
    """The search of BranchAndBound.search (Hess et al. §V-B, depth-first, best child first):
    (angle index, dr, dc, score) of the best translation and angle scoring above ``min_score``,
    angle −1 if none. Level h of ``levels`` (depth × cells, bytes) holds the maximum over 2^h × 2^h
    blocks; a point whose cell lies within ``margin`` of the border reads the floor wherever the
    window shifts it."""
    n_ang, n = len(angles), len(points)
    idx = np.empty((n_ang, n), np.int64)
    count = np.zeros(n_ang, np.int64)
    for a in range(n_ang):
        c, s = math.cos(angles[a]), math.sin(angles[a])
        for i in range(n):
            x = c * points[i, 0] - s * points[i, 1] + cx
            y = s * points[i, 0] + c * points[i, 1] + cy
            col = int(math.floor((x - origin_x) / res))
            row = int(math.floor((y - origin_y) / res))
            if margin <= row < height - margin and margin <= col < width - margin:
                idx[a, count[a]] = row * width + col
                count[a] += 1
    scale = 255.0 * n

    top = depth - 1
    offsets = np.arange(-w_cells, w_cells + 1, 1 << top)
    blocks = len(offsets) * len(offsets)
    tops = np.empty(n_ang * blocks)
    for a in range(n_ang):
        for i in range(len(offsets)):
            for j in range(len(offsets)):
                tops[a * blocks + i * len(offsets) + j] = _bound(levels[top], idx[a], count[a], n, offsets[i] * width
                                                                 + offsets[j], floor, scale)
    best_a, best_dr, best_dc, best = -1, 0, 0, min_score
    # A stack of (level, angle, dr, dc, bound); children pushed worst first, so the best is next.
    stack = np.empty((4 * depth + 4, 4), np.int64)
    stack_bound = np.empty(4 * depth + 4)
    child = np.empty((4, 3), np.int64)
    child_bound = np.empty(4)
    for flat in np.argsort(-tops, kind="mergesort"):
        if tops[flat] <= best:
            break
        a = flat // blocks
        rest = flat % blocks
        stack[0, 0], stack[0, 1] = top, a
        stack[0, 2], stack[0, 3] = offsets[rest // len(offsets)], offsets[rest % len(offsets)]
        stack_bound[0] = tops[flat]
        size = 1
        while size:
            size -= 1
            level, a, dr, dc = stack[size, 0], stack[size, 1], stack[size, 2], stack[size, 3]
            if stack_bound[size] <= best:
                continue                 # its later siblings are no better: sorted
            if level == 0:
                best_a, best_dr, best_dc, best = a, dr, dc, stack_bound[size]
                continue
            half = 1 << (level - 1)
            k = 0
            for ddr, ddc in ((0, 0), (0, half), (half, 0), (half, half)):
                if dr + ddr <= w_cells and dc + ddc <= w_cells:
                    child[k, 0], child[k, 1], child[k, 2] = level - 1, dr + ddr, dc + ddc
                    child_bound[k] = _bound(levels[level - 1], idx[a], count[a], n,
                                            (dr + ddr) * width + dc + ddc, floor, scale)
                    k += 1
            order = np.argsort(-child_bound[:k], kind="mergesort")
            for m in range(k - 1, -1, -1):       # worst first onto the stack
                q = order[m]
                stack[size, 0], stack[size, 1] = child[q, 0], a
                stack[size, 2], stack[size, 3] = child[q, 1], child[q, 2]
                stack_bound[size] = child_bound[q]
                size += 1
    return best_a, best_dr, best_dc, best


@njit(cache=True, nogil=True, inline="always")
def _bound(level, idx, count, n, shift, floor, scale):
    """The mean over the scan's points of the block maxima they read at ``shift``: a bound of the
    score of every translation in the block (points off the grid read the floor)."""
    total = 0
    for i in range(count):
        total += level[idx[i] + shift]
    return (total + (n - count) * floor) / scale
