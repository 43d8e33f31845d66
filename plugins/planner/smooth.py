"""Line geometry on the cost grid: the cost of a polyline, line-of-sight smoothing of a grid path,
and resampling. Pure functions, no bus.

The conventions are ``search``'s: ``cost[row, col]`` float32 per cell length (≥ 1, inf impassable);
points are (row, col) in cell units with cell centres on integers, so cell (r, c) covers
[r - ½, r + ½] × [c - ½, c + ½] (``GridGeometry.to_point(row, col)`` turns them into metres).

A segment's cost is the integral of the piecewise-constant cost field along it: Σ length in each
cell × that cell's cost. A segment is passable when every cell it touches is — the supercover of
the segment, which includes both cells beside a corner it passes exactly through, as ``astar``
forbids cutting such a corner. Leaving the grid counts as impassable. The first cell of a polyline
may be impassable (the rover can stand in an inflated cell); the stretch inside it is charged at
the cost of the cell the polyline enters next, the rule ``astar`` applies to its start, so that
``path_cost(result.cells, cost)`` equals ``result.cost`` (to rounding).
"""

from __future__ import annotations

import math
from numbers import Real

import numpy as np
from numba import njit

from sojourn.plugins.planner.search import check_cost

__all__ = ["densify", "path_cost", "smooth"]

# Crossings of a row and a column boundary closer than this (in the segment's parameter, 0..1) are
# one corner: it catches the exact corners of centre-to-centre segments through rounding.
_CORNER_EPS = 1e-9


@njit(cache=True)
def _blocked(cost, r, c):
    return r < 0 or r >= cost.shape[0] or c < 0 or c >= cost.shape[1] or cost[r, c] == np.inf


@njit(cache=True)
def _segment_cost(cost, y0, x0, y1, x1, relax_first, budget):
    """The integrated cost of the segment (y0, x0) → (y1, x1) (row, col; cell centres on integers),
    or inf if it touches an impassable cell or leaves the grid, or as soon as it exceeds ``budget``.
    With ``relax_first`` an impassable first cell is charged at the cost of the next cell."""
    # Shifted so that cell (r, c) is [r, r + 1) × [c, c + 1) and floor() finds it.
    u0, v0, u1, v1 = y0 + 0.5, x0 + 0.5, y1 + 0.5, x1 + 0.5
    du, dv = u1 - u0, v1 - v0
    length = math.sqrt(du * du + dv * dv)
    r, c = int(math.floor(u0)), int(math.floor(v0))
    if r < 0 or r >= cost.shape[0] or c < 0 or c >= cost.shape[1]:
        return np.inf
    if length == 0.0:
        return 0.0 if (relax_first or cost[r, c] != np.inf) else np.inf
    sr = 1 if du > 0 else -1
    sc = 1 if dv > 0 else -1
    # The parameter t (0..1) at which the segment crosses the next row / column boundary, computed
    # from the boundary each time rather than accumulated, so rounding does not build up along a
    # long segment and the two crossings of a corner stay within _CORNER_EPS.
    inv_u = 1.0 / du if du != 0.0 else 0.0
    inv_v = 1.0 / dv if dv != 0.0 else 0.0
    t_row = ((r + (1 if sr > 0 else 0)) - u0) * inv_u if du != 0.0 else np.inf
    t_col = ((c + (1 if sc > 0 else 0)) - v0) * inv_v if dv != 0.0 else np.inf
    t = 0.0
    total = 0.0
    pending = 0.0          # length inside an impassable first cell, charged at the next cell's cost
    first = True
    while True:
        t_next = min(t_row, t_col, 1.0)
        piece = (t_next - t) * length
        cc = cost[r, c]
        if cc == np.inf:
            if not (first and relax_first):
                return np.inf
            pending += piece
        elif piece > 0.0:
            total += (piece + pending) * cc
            pending = 0.0
        if total > budget:
            return np.inf
        if t_next >= 1.0:
            break
        if abs(t_row - t_col) <= _CORNER_EPS:
            # Through a corner: the two cells beside it are touched too.
            if _blocked(cost, r + sr, c) or _blocked(cost, r, c + sc):
                return np.inf
            r += sr
            c += sc
            t = min(t_row, t_col)
        elif t_row < t_col:
            r += sr
            t = t_row
        else:
            c += sc
            t = t_col
        if r < 0 or r >= cost.shape[0] or c < 0 or c >= cost.shape[1]:
            return np.inf
        t_row = ((r + (1 if sr > 0 else 0)) - u0) * inv_u if du != 0.0 else np.inf
        t_col = ((c + (1 if sc > 0 else 0)) - v0) * inv_v if dv != 0.0 else np.inf
        first = False
    if pending > 0.0:
        return np.inf      # never left the impassable first cell
    return total


@njit(cache=True)
def _polyline_cost(points, cost):
    total = 0.0
    moved = False          # the first cell is relaxed until the polyline leaves its first point
    for k in range(points.shape[0] - 1):
        total += _segment_cost(cost, points[k, 0], points[k, 1], points[k + 1, 0], points[k + 1, 1],
                               not moved, np.inf)
        moved = moved or points[k + 1, 0] != points[0, 0] or points[k + 1, 1] != points[0, 1]
        if total == np.inf:
            break
    return total


@njit(cache=True)
def _shortcut(points, cost, tolerance):
    """Indices of the points kept by line-of-sight shortcutting (see ``smooth``)."""
    n = points.shape[0]
    cum = np.zeros(n)
    for k in range(1, n):
        cum[k] = cum[k - 1] + _segment_cost(cost, points[k - 1, 0], points[k - 1, 1], points[k, 0], points[k, 1],
                                            k == 1, np.inf)
    # The slack lets a collinear stretch be replaced by its own straight segment at tolerance 0,
    # which summing in another order would otherwise refuse by an ulp.
    factor = (1.0 + tolerance) * (1.0 + 1e-12)
    kept = np.empty(n, np.int64)
    kept[0] = 0
    m = 1
    i = 0
    while i < n - 1:
        nxt = i + 1        # the path's own step: passable and at its own cost by construction
        for j in range(n - 1, i + 1, -1):
            budget = factor * (cum[j] - cum[i])
            dy, dx = points[j, 0] - points[i, 0], points[j, 1] - points[i, 1]
            if math.sqrt(dy * dy + dx * dx) > budget:
                continue   # every cost is ≥ 1: the segment costs at least its length
            c = _segment_cost(cost, points[i, 0], points[i, 1], points[j, 0], points[j, 1], i == 0, budget)
            if c <= budget and c != np.inf:
                nxt = j
                break
        kept[m] = nxt
        m += 1
        i = nxt
    return kept[:m]


def _points(name: str, points, integer: bool = False) -> np.ndarray:
    a = np.asarray(points)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] == 0:
        raise ValueError(f"{name} must be an (N, 2) array of (row, col) with N ≥ 1, got shape {a.shape}")
    if integer and not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"{name} must be integer (row, col) cells, got {a.dtype}")
    if not integer and not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise ValueError(f"{name} must be numeric (row, col) points, got {a.dtype}")
    a = np.ascontiguousarray(a, dtype=np.float64)
    if not np.isfinite(a).all():
        raise ValueError(f"{name} holds a non-finite coordinate")
    return a


def path_cost(points, cost: np.ndarray) -> float:
    """The integrated cost of the polyline ``points`` ((M, 2) (row, col), cell units) over ``cost``,
    in cell units: for each cell, the length of polyline inside it × its cost. ``inf`` if the polyline
    touches an impassable cell or leaves the grid (its first cell excepted, see the module's
    docstring). A single point costs 0."""
    cost = check_cost(cost)
    p = _points("points", points)
    if p.shape[0] == 1:
        return float(_segment_cost(cost, p[0, 0], p[0, 1], p[0, 0], p[0, 1], True, np.inf))
    return float(_polyline_cost(p, cost))


def smooth(cells, cost: np.ndarray, tolerance: float = 0.05) -> np.ndarray:
    """Line-of-sight shortcutting of a grid path: the kept points, (M, 2) float64 (row, col) cell
    centres from the first cell to the last.

    From each kept point it jumps to the farthest later point of the path whose straight segment
    is passable (every cell it touches, see the module's docstring) and costs at most
    (1 + ``tolerance``) × the stretch of path it replaces; the next point always qualifies. So the
    smoothed path crosses no impassable cell and costs at most (1 + tolerance) × the path's cost.
    ``cells`` is (N, 2) integer (row, col), e.g. ``astar(...).cells``; it must itself be passable.
    """
    cost = check_cost(cost)
    p = _points("cells", cells, integer=True)
    if isinstance(tolerance, bool) or not isinstance(tolerance, Real) or not (math.isfinite(tolerance)
                                                                              and tolerance >= 0):
        raise ValueError(f"tolerance must be a finite number ≥ 0, got {tolerance!r}")
    if not np.isfinite(_polyline_cost(p, cost)):
        raise ValueError("cells cross an impassable cell or leave the grid: there is no passable path to smooth")
    # Repeated cells would make zero-length steps that the shortcutting need not consider.
    d = np.any(np.diff(p, axis=0) != 0, axis=1)
    p = np.concatenate([p[:1], p[1:][d]])
    return p[_shortcut(p, cost, float(tolerance))]


def densify(points, step: float) -> np.ndarray:
    """The polyline resampled so that consecutive points are at most ``step`` apart (in the points'
    units): each segment is cut into equal parts, every original vertex is kept (corners stay where
    they are) and repeated points are dropped. (M, 2) float64."""
    p = _points("points", points)
    if isinstance(step, bool) or not isinstance(step, Real) or not (math.isfinite(step) and step > 0):
        raise ValueError(f"step must be a finite number > 0, got {step!r}")
    d = np.diff(p, axis=0)
    keep = np.hypot(d[:, 0], d[:, 1]) > 0
    p = np.concatenate([p[:1], p[1:][keep]])
    if len(p) == 1:
        return p
    d = np.diff(p, axis=0)
    parts = np.ceil(np.hypot(d[:, 0], d[:, 1]) / step).astype(np.int64)
    seg = np.repeat(np.arange(len(d)), parts)
    frac = (np.arange(parts.sum()) - np.repeat(np.cumsum(parts) - parts, parts)) / np.repeat(parts, parts)
    return np.concatenate([p[seg] + d[seg] * frac[:, None], p[-1:]])
