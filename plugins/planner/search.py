"""The global planner's grid search: A* over a cost grid, as a pure function (no bus, no state).

Conventions, shared with ``smooth.py``:

- ``cost[row, col]``, row = y index, col = x index: the layout of a ROS OccupancyGrid's data
  (``data[row * width + col]``), so ``sojourn.plugins.navigation.costmap.GridGeometry`` converts
  between cells and metres (``to_point(row, col)`` gives a cell's centre).
- Lengths are in cells. A finite cost c ≥ 1 is what it costs to travel one cell length through that
  cell (1 = free ground; more near hazards or in unknown space); ``np.inf`` is impassable. A path's
  cost is therefore in cell units: on free ground it is its length in cells.
- A cell is addressed by its integer (row, col); as a point, (row, col) is its centre, and the cell
  covers [row - ½, row + ½] × [col - ½, col + ½].
- Moves are 8-connected. A move costs its length (1 or √2) × the mean of the two cells' costs, which
  is the integral of the cost field along the straight segment between the two centres (half of it
  lies in each cell), so ``smooth.path_cost`` of a found path equals its ``cost``. A diagonal move
  needs both cells beside it passable: the rover does not squeeze between two corners.
- The start may be an impassable cell (the rover's centre can sit in an inflated cell, and refusing
  to plan would strand it). Leaving it is charged as if it had the cost of the cell stepped into;
  the caller relaxes the costs around the rover if it wants more than that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral

import numpy as np
from numba import njit

__all__ = ["SearchResult", "astar", "check_cost", "octile"]

SQRT2 = math.sqrt(2.0)

# Reasons a search finds nothing; the planner passes them on to whoever asked for the plan.
GOAL_IMPASSABLE = "goal is impassable"
UNREACHABLE = "no path: the goal is not reachable from the start"
OUTSIDE = "start or goal outside the grid"


@dataclass(frozen=True, eq=False)
class SearchResult:
    """What ``astar`` found.

    found: whether a path exists. cells: (N, 2) int64 (row, col) from the start to the goal
    inclusive, read-only, empty (0, 2) when not found. cost: the path's cost in cell units
    (``inf`` when not found). expanded: how many cells the search expanded (a measure of its work).
    reason: "" when found, else why not.
    """

    found: bool
    cells: np.ndarray
    cost: float
    expanded: int
    reason: str = ""


def octile(a: tuple[int, int], b: tuple[int, int]) -> float:
    """The length in cells of the shortest 8-connected path between two cells on a free grid."""
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return float(max(dr, dc) - min(dr, dc) + SQRT2 * min(dr, dc))


@njit(cache=True)
def _first_invalid(cost):
    # `not (v >= 1)` is also true for NaN; +inf passes, -inf does not.
    flat = cost.ravel()
    for i in range(flat.size):
        if not (flat[i] >= 1.0):
            return i
    return -1


def check_cost(cost) -> np.ndarray:
    """The cost grid as a C-contiguous float32 array, or ValueError saying what is wrong with it.

    Only float32 is taken: casting silently would let an int8 OccupancyGrid (-1 unknown, 0–100)
    through as if its numbers were costs, and float64 would compile a second copy of every kernel.
    """
    if not isinstance(cost, np.ndarray):
        raise ValueError(f"cost must be a numpy array, got {type(cost).__name__}")
    if cost.ndim != 2:
        raise ValueError(f"cost must be 2-D (rows, cols), got shape {cost.shape}")
    if cost.shape[0] == 0 or cost.shape[1] == 0:
        raise ValueError(f"cost grid is empty (shape {cost.shape})")
    if cost.dtype != np.float32:
        raise ValueError(f"cost must be float32 (cost per cell, ≥ 1, inf = impassable), got {cost.dtype}; "
                         "an occupancy grid must be mapped to costs first")
    cost = np.ascontiguousarray(cost)
    bad = _first_invalid(cost)
    if bad >= 0:
        r, c = divmod(int(bad), cost.shape[1])
        raise ValueError(f"cost[{r}, {c}] = {cost[r, c]}: every cost must be ≥ 1 (1 = free ground) or +inf "
                         "(impassable); NaN, negative and values below 1 are not costs")
    return cost


def _cell(name: str, value) -> tuple[int, int]:
    try:
        r, c = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (row, col) pair of integers, got {value!r}") from None
    for v in (r, c):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, Integral):
            raise ValueError(f"{name} must be a (row, col) pair of integers, got {value!r}")
    return int(r), int(c)


# On open ground a whole parallelogram of cells has the same f = g + h, and rounding in g orders
# them arbitrarily: the search would expand most of them. Ordering by g + h·(1 + TIE) prefers
# the cell nearer the goal among equal f, at a price of at most TIE (relative) over the optimum.
TIE = 1e-7

# Before searching, a flood fill from the goal of up to 1/SEAL_BUDGET of the grid's cells looks for
# a goal sealed in a pocket (see _goal_sealed): a quarter of a millisecond on a 600 × 600 grid,
# against the tens a search takes to exhaust what the start reaches.
SEAL_BUDGET = 16


@njit(cache=True)
def _octile(dr, dc):
    dr, dc = abs(dr), abs(dc)
    return (max(dr, dc) - min(dr, dc)) + SQRT2 * min(dr, dc)


@njit(cache=True)
def _before(ka, na, kb, nb):
    # Lower key first, then the lower cell index: a total order, so the order of expansion (and so
    # the path) depends on nothing but the input.
    return ka < kb or (ka == kb and na < nb)


# The open list is a 4-ary min-heap of (key, cell) indexed by cell (``pos``), so that a better g
# moves a cell up in place instead of adding a stale copy: half the entries and a shallower heap,
# which halved the search's time on bench/planner.py's layouts against a binary heap with stale
# copies.

@njit(cache=True)
def _sift_up(key, node, pos, i, k, v):
    while i > 0:
        p = (i - 1) >> 2
        if not _before(k, v, key[p], node[p]):
            break
        key[i], node[i] = key[p], node[p]
        pos[node[i]] = i
        i = p
    key[i], node[i] = k, v
    pos[v] = i


@njit(cache=True)
def _sift_down(key, node, pos, size, k, v):
    i = 0
    while True:
        first = 4 * i + 1
        if first >= size:
            break
        best, kb, vb = first, key[first], node[first]
        for ch in range(first + 1, min(first + 4, size)):
            if _before(key[ch], node[ch], kb, vb):
                best, kb, vb = ch, key[ch], node[ch]
        if not _before(kb, vb, k, v):
            break
        key[i], node[i] = kb, vb
        pos[vb] = i
        i = best
    key[i], node[i] = k, v
    pos[v] = i


_UNSEEN, _CLOSED = -1, -2


@njit(cache=True)
def _astar(cost, sr, sc, gr, gc):
    """(found, path cost, cells expanded, path cells (N, 2) int64 start..goal)."""
    rows, cols = cost.shape
    flat = cost.ravel()
    n = flat.size
    # pos: the cell's place in the heap, or _UNSEEN / _CLOSED. g and parent are read only for cells
    # seen, so they need no filling.
    pos = np.full(n, _UNSEEN, np.int32)
    g = np.empty(n)
    parent = np.empty(n, np.int32)
    key = np.empty(n)
    node = np.empty(n, np.int32)
    start, goal = sr * cols + sc, gr * cols + gc

    dr = np.array([-1, 1, 0, 0, -1, -1, 1, 1])
    dc = np.array([0, 0, -1, 1, -1, 1, -1, 1])
    step = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2])
    w = 1.0 + TIE

    g[start] = 0.0
    parent[start] = -1
    key[0], node[0], pos[start] = _octile(sr - gr, sc - gc) * w, start, 0
    size = 1
    expanded = 0
    found = False
    while size > 0:
        cur = node[0]
        pos[cur] = _CLOSED
        size -= 1
        if size > 0:
            _sift_down(key, node, pos, size, key[size], node[size])
        if cur == goal:
            found = True
            break
        expanded += 1
        r, c = cur // cols, cur % cols
        g_cur = g[cur]
        c_cur = flat[cur]
        for k in range(8):
            nr, nc = r + dr[k], c + dc[k]
            if nr < 0 or nr >= rows or nc < 0 or nc >= cols:
                continue
            nb = nr * cols + nc
            p = pos[nb]
            c_nb = flat[nb]
            if p == _CLOSED or c_nb == np.inf:
                continue
            if k >= 4 and (flat[r * cols + nc] == np.inf or flat[nr * cols + c] == np.inf):
                continue
            # Only the start can be impassable here; leaving it costs what the cell stepped into does.
            # (In float64: a float32 sum would round the costs' mean at 6e-8.)
            c_from = np.float64(c_cur if c_cur != np.inf else c_nb)
            g_nb = g_cur + step[k] * 0.5 * (c_from + np.float64(c_nb))
            if p != _UNSEEN and g_nb >= g[nb]:
                continue
            g[nb] = g_nb
            parent[nb] = cur
            if p == _UNSEEN:
                p = size
                size += 1
            _sift_up(key, node, pos, p, g_nb + _octile(nr - gr, nc - gc) * w, nb)

    if not found:
        return False, np.inf, expanded, np.empty((0, 2), np.int64)
    length = 1
    v = goal
    while v != start:
        v = parent[v]
        length += 1
    cells = np.empty((length, 2), np.int64)
    v = goal
    for i in range(length - 1, -1, -1):
        cells[i, 0], cells[i, 1] = v // cols, v % cols
        v = parent[v]
    return True, g[goal], expanded, cells


@njit(cache=True)
def _goal_sealed(cost, sr, sc, gr, gc, budget):
    """True if the goal's region is sealed off from the start, found by a flood fill from the goal
    of at most ``budget`` cells; False if the fill met the start or ran out of budget.

    A diagonal move needs both cells beside it passable, so two cells are connected by such moves
    exactly when they are 4-connected: a 4-neighbour fill finds the goal's region, and a goal in a
    small pocket (a rock's inside, a closed crater) is answered without the search exhausting
    everything the start can reach.
    """
    rows, cols = cost.shape
    flat = cost.ravel()
    seen = np.zeros(flat.size, np.uint8)
    queue = np.empty(budget, np.int64)
    start, goal = sr * cols + sc, gr * cols + gc
    queue[0] = goal
    seen[goal] = 1
    head, tail = 0, 1
    dr = np.array([-1, 1, 0, 0])
    dc = np.array([0, 0, -1, 1])
    while head < tail:
        cur = queue[head]
        head += 1
        r, c = cur // cols, cur % cols
        for k in range(4):
            nr, nc = r + dr[k], c + dc[k]
            if nr < 0 or nr >= rows or nc < 0 or nc >= cols:
                continue
            nb = nr * cols + nc
            if nb == start:
                return False  # the start may be impassable: reaching its cell is enough
            if seen[nb] or flat[nb] == np.inf:
                continue
            if tail == budget:
                return False
            seen[nb] = 1
            queue[tail] = nb
            tail += 1
    return True


def _fail(reason: str, expanded: int = 0) -> SearchResult:
    cells = np.empty((0, 2), np.int64)
    cells.setflags(write=False)
    return SearchResult(False, cells, math.inf, expanded, reason)


def astar(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> SearchResult:
    """The least-cost 8-connected path from ``start`` to ``goal`` over ``cost`` (see the module's
    docstring for the conventions: (row, col) cells, cost per cell length ≥ 1 or inf, move cost =
    length × mean of the two cells' costs, no corner cutting, the start may be impassable).

    Optimal to within ``TIE`` (1e-7) relative: the octile-distance heuristic is admissible and
    consistent because every cost is ≥ 1, and is weighted by 1 + TIE only to break the ties of open
    ground towards the goal. Deterministic: entries are ordered by (key, cell index), so the same
    input always gives the same path. ``expanded`` counts the cells whose neighbours were examined;
    it is 0 when a flood fill from the goal found it sealed off before any search.

    Bad arguments (a cost grid that is not 2-D float32 costs, a start or goal that is not a pair of
    integers) raise ValueError; a start or goal outside the grid, an impassable goal and an
    unreachable goal are answers, returned with ``found=False`` and the reason.
    """
    cost = check_cost(cost)
    sr, sc = _cell("start", start)
    gr, gc = _cell("goal", goal)
    rows, cols = cost.shape
    if not (0 <= sr < rows and 0 <= sc < cols and 0 <= gr < rows and 0 <= gc < cols):
        return _fail(OUTSIDE)
    if not math.isfinite(cost[gr, gc]):
        return _fail(GOAL_IMPASSABLE)
    if (sr, sc) != (gr, gc) and _goal_sealed(cost, sr, sc, gr, gc, max(1024, cost.size // SEAL_BUDGET)):
        return _fail(UNREACHABLE)
    found, total, expanded, cells = _astar(cost, sr, sc, gr, gc)
    if not found:
        return _fail(UNREACHABLE, int(expanded))
    cells.setflags(write=False)
    return SearchResult(True, cells, float(total), int(expanded))
