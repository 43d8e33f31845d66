"""The global planner's search and smoothing as pure functions: A* against known answers and a
brute-force Dijkstra, the gap and corner rules, smoothing's guarantees, resampling, bad inputs."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from sojourn.plugins.planner.search import GOAL_IMPASSABLE, OUTSIDE, UNREACHABLE, astar, octile
from sojourn.plugins.planner.smooth import densify, path_cost, smooth

INF = np.inf
MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


def grid(rows, cols, value=1.0):
    return np.full((rows, cols), value, np.float32)


def step_cost(cost, a, b, start):
    """The documented move cost, with the impassable-start rule; inf if the move is not allowed."""
    (r, c), (nr, nc) = a, b
    ca, cb = float(cost[r, c]), float(cost[nr, nc])
    if (r, c) == start and math.isinf(ca):
        ca = cb
    if math.isinf(ca) or math.isinf(cb):
        return INF
    if r != nr and c != nc and (math.isinf(cost[r, nc]) or math.isinf(cost[nr, c])):
        return INF
    return math.hypot(nr - r, nc - c) * (ca + cb) / 2


def brute_force(cost, start, goal):
    """The least cost from start to goal by scipy's Dijkstra over every allowed move."""
    rows, cols = cost.shape
    src, dst, w = [], [], []
    for r in range(rows):
        for c in range(cols):
            for dr, dc in MOVES:
                nr, nc = r + dr, c + dc
                if 0 <= nr < rows and 0 <= nc < cols:
                    s = step_cost(cost, (r, c), (nr, nc), start)
                    if math.isfinite(s):
                        src.append(r * cols + c)
                        dst.append(nr * cols + nc)
                        w.append(s)
    graph = csr_matrix((w, (src, dst)), shape=(rows * cols, rows * cols))
    return dijkstra(graph, directed=True, indices=start[0] * cols + start[1])[goal[0] * cols + goal[1]]


def check_path(cost, result, start, goal):
    """A found path is a chain of allowed moves from start to goal whose costs add up to its cost."""
    cells = result.cells
    assert result.found and result.reason == ""
    assert tuple(cells[0]) == start and tuple(cells[-1]) == goal
    total = 0.0
    for a, b in zip(cells[:-1], cells[1:]):
        assert max(abs(b - a)) == 1
        total += step_cost(cost, tuple(a), tuple(b), start)
    assert total == pytest.approx(result.cost, rel=1e-9)
    assert path_cost(cells, cost) == pytest.approx(result.cost, rel=1e-9)


def rock_grid(seed, size=60, rocks=25, inflate=2.0, unknown=0.15):
    """A small rock field: impassable within ``inflate`` cells of a rock, a cost decaying beyond it,
    a share of unknown cells at 1.5."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:size, :size]
    rock = np.zeros((size, size), bool)
    for (cy, cx), r in zip(rng.uniform(0, size, (rocks, 2)), rng.uniform(0.5, 4, rocks)):
        rock |= np.hypot(yy - cy, xx - cx) <= r
    d = ndimage.distance_transform_edt(~rock)
    cost = np.where(d <= inflate, INF, 1.0 + 4.0 * np.exp(-(d - inflate) / 2.0))
    cost[rng.random((size, size)) < unknown] = 1.5
    cost[d <= inflate] = INF
    return cost.astype(np.float32)


def free_pairs(cost, n, seed, min_dist=10):
    rng = np.random.default_rng(seed)
    free = np.argwhere(np.isfinite(cost))
    out = []
    while len(out) < n:
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        if np.hypot(*(a - b)) >= min_dist:
            out.append((tuple(int(v) for v in a), tuple(int(v) for v in b)))
    return out


# -- A* -------------------------------------------------------------------------------------------

def test_an_empty_grid_gives_the_octile_distance():
    cost = grid(20, 30)
    for start, goal in [((2, 3), (17, 25)), ((0, 0), (19, 0)), ((5, 29), (5, 0)), ((19, 29), (0, 0))]:
        r = astar(cost, start, goal)
        check_path(cost, r, start, goal)
        assert r.cost == pytest.approx(octile(start, goal), rel=1e-9)
        assert len(r.cells) == max(abs(start[0] - goal[0]), abs(start[1] - goal[1])) + 1
    # The tie-break towards the goal keeps the search on the straight line on open ground.
    assert astar(cost, (2, 3), (17, 25)).expanded == 22


def test_on_a_uniform_cost_the_path_costs_its_length_times_the_cost():
    r = astar(grid(10, 10, 3.0), (0, 0), (9, 4))
    assert r.cost == pytest.approx(3.0 * octile((0, 0), (9, 4)), rel=1e-9)


def test_the_start_is_the_goal():
    r = astar(grid(5, 5), (2, 2), (2, 2))
    assert r.found and r.cost == 0.0 and r.cells.tolist() == [[2, 2]]


def inflated_wall(gap, radius=2, rows=30, cols=40, at=15, gap_at=17):
    """A wall across the grid at row ``at`` with a gap of ``gap`` cells from column ``gap_at``, the
    cells within ``radius`` of it impassable (the hazard map's inflation): a point passes the gap
    only if it is at least 2 · radius + 1 cells wide."""
    wall = np.zeros((rows, cols), bool)
    wall[at, :] = True
    wall[at, gap_at:gap_at + gap] = False
    d = ndimage.distance_transform_edt(~wall)
    return np.where(d <= radius, INF, 1.0).astype(np.float32)


def test_a_gap_one_cell_wider_than_needed_is_passed_through():
    cost = inflated_wall(gap=6)                          # leaves two columns passable: 19 and 20
    assert np.isfinite(cost[15]).sum() == 2
    r = astar(cost, (3, 5), (27, 35))
    check_path(cost, r, (3, 5), (27, 35))
    crossing = r.cells[r.cells[:, 0] == 15]
    assert len(crossing) and set(crossing[:, 1]) <= {19, 20}
    assert np.isfinite(cost[r.cells[:, 0], r.cells[:, 1]]).all()
    assert r.cost == pytest.approx(brute_force(cost, (3, 5), (27, 35)), rel=1e-6)


def test_a_gap_too_narrow_gives_no_path_and_says_so():
    cost = inflated_wall(gap=4)
    assert not np.isfinite(cost[15]).any()
    r = astar(cost, (3, 5), (27, 35))
    assert not r.found and r.reason == UNREACHABLE
    assert r.cells.shape == (0, 2) and r.cost == INF


def test_diagonal_moves_do_not_cut_corners():
    # A wall staggered by one cell leaves a slit only corner to corner: closed to the rover.
    cost = grid(20, 30)
    cost[10, :15] = INF
    cost[11, 15:] = INF
    r = astar(cost, (2, 2), (18, 25))
    assert not r.found and r.reason == UNREACHABLE
    # Two impassable cells meeting at a corner between the start and the goal: the path goes round.
    cost = grid(6, 6)
    cost[2, 3] = cost[3, 2] = INF
    r = astar(cost, (2, 2), (3, 3))
    check_path(cost, r, (2, 2), (3, 3))
    assert len(r.cells) > 2 and r.cost > 2
    assert r.cost == pytest.approx(brute_force(cost, (2, 2), (3, 3)), rel=1e-9)


def test_an_impassable_goal_fails_with_its_reason():
    cost = grid(10, 10)
    cost[7, 7] = INF
    r = astar(cost, (1, 1), (7, 7))
    assert not r.found and r.reason == GOAL_IMPASSABLE and r.expanded == 0 and r.cells.shape == (0, 2)


def test_outside_the_grid_is_an_answer_not_an_error():
    for start, goal in [((-1, 0), (5, 5)), ((0, 0), (5, 10)), ((10, 0), (0, 0))]:
        r = astar(grid(10, 10), start, goal)
        assert not r.found and r.reason == OUTSIDE


def test_a_start_on_an_impassable_cell_still_finds_the_way_out():
    cost = rock_grid(3)
    # An impassable cell on the edge of an inflated zone: where a rover that slid into it stands.
    blocked = ~np.isfinite(cost)
    edge = blocked & ndimage.binary_dilation(~blocked, np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool))
    start = tuple(int(v) for v in np.argwhere(edge)[len(np.argwhere(edge)) // 2])
    goal = next(p for p, _ in free_pairs(cost, 50, 1) if np.hypot(p[0] - start[0], p[1] - start[1]) > 15)
    r = astar(cost, start, goal)
    assert r.found, r.reason
    assert tuple(r.cells[0]) == start and np.isfinite(cost[r.cells[1:, 0], r.cells[1:, 1]]).all()
    check_path(cost, r, start, goal)
    assert r.cost == pytest.approx(brute_force(cost, start, goal), rel=1e-6)


def test_a_goal_sealed_in_a_pocket_is_answered_without_a_search():
    cost = grid(200, 200)
    yy, xx = np.mgrid[:200, :200]
    cost[np.abs(np.hypot(yy - 150, xx - 150) - 10) < 1.5] = INF
    r = astar(cost, (10, 10), (150, 150))
    assert not r.found and r.reason == UNREACHABLE and r.expanded == 0
    # ... and the reverse, a start sealed in: the search exhausts the pocket.
    r = astar(cost, (150, 150), (10, 10))
    assert not r.found and r.reason == UNREACHABLE and 0 < r.expanded < 1000


@pytest.mark.parametrize("seed", range(6))
def test_the_cost_equals_a_brute_force_dijkstra(seed):
    rng = np.random.default_rng(seed)
    cost = rng.uniform(1, 6, (24, 27)).astype(np.float32)
    cost[rng.random(cost.shape) < 0.25] = INF
    passable = np.argwhere(np.isfinite(cost))
    reached = 0
    for _ in range(8):
        start = tuple(int(v) for v in passable[rng.integers(len(passable))])
        goal = tuple(int(v) for v in passable[rng.integers(len(passable))])
        want = brute_force(cost, start, goal)
        r = astar(cost, start, goal)
        assert r.found == math.isfinite(want), (start, goal, r.reason)
        if r.found:
            reached += 1
            check_path(cost, r, start, goal)
            assert r.cost == pytest.approx(want, rel=1e-6)
        else:
            assert r.reason == UNREACHABLE
    assert reached >= 2


def test_the_same_input_gives_the_same_path():
    cost = rock_grid(5)
    for start, goal in free_pairs(cost, 5, 2):
        a, b = astar(cost, start, goal), astar(cost.copy(), start, goal)
        assert a.found == b.found and a.cost == b.cost and a.expanded == b.expanded
        assert np.array_equal(a.cells, b.cells)
    # Open ground is all ties: still one answer.
    open_ground = grid(40, 40)
    paths = {astar(open_ground, (0, 0), (39, 20)).cells.tobytes() for _ in range(3)}
    assert len(paths) == 1


def test_the_result_is_frozen():
    r = astar(grid(5, 5), (0, 0), (4, 4))
    with pytest.raises(AttributeError):
        r.found = False
    with pytest.raises(ValueError):
        r.cells[0, 0] = 3


# -- path cost ------------------------------------------------------------------------------------

def exact_segment_cost(cost, p, q):
    """The line integral by exact crossing parameters (Fractions), for checking path_cost."""
    (y0, x0), (y1, x1) = [Fraction(float(v)) for v in p], [Fraction(float(v)) for v in q]
    ts = {Fraction(0), Fraction(1)}
    for a0, a1 in ((y0, y1), (x0, x1)):
        if a0 != a1:
            lo, hi = sorted((a0, a1))
            k = math.floor(lo + Fraction(1, 2))
            while Fraction(k) + Fraction(1, 2) < hi:
                ts.add((Fraction(k) + Fraction(1, 2) - a0) / (a1 - a0))
                k += 1
    ts = sorted(t for t in ts if 0 <= t <= 1)
    length = math.hypot(float(y1 - y0), float(x1 - x0))
    total = 0.0
    for t0, t1 in zip(ts[:-1], ts[1:]):
        tm = (t0 + t1) / 2
        r, c = math.floor(y0 + tm * (y1 - y0) + Fraction(1, 2)), math.floor(x0 + tm * (x1 - x0) + Fraction(1, 2))
        total += float(t1 - t0) * length * float(cost[r, c])
    return total


def test_path_cost_is_the_line_integral_of_the_cost():
    rng = np.random.default_rng(0)
    cost = rng.uniform(1, 5, (30, 30)).astype(np.float32)
    for _ in range(40):
        p, q = rng.uniform(0, 29, 2), rng.uniform(0, 29, 2)
        assert path_cost(np.array([p, q]), cost) == pytest.approx(exact_segment_cost(cost, p, q), rel=1e-9)
    # Straight across a uniform grid: length × cost; a single point costs nothing.
    assert path_cost(np.array([[2.0, 1.0], [2.0, 11.0], [8.0, 19.0]]), grid(20, 20, 2.0)) == pytest.approx(40.0)
    assert path_cost(np.array([[3, 3]]), grid(5, 5)) == 0.0


def test_path_cost_is_inf_through_an_impassable_cell_a_cut_corner_or_off_the_grid():
    cost = grid(10, 10)
    cost[5, 5] = INF
    assert path_cost(np.array([[5, 0], [5, 9]]), cost) == INF
    assert path_cost(np.array([[4, 0], [4, 9]]), cost) == pytest.approx(9.0)
    cost = grid(10, 10)
    cost[4, 5] = INF                                       # the segment (4, 4) → (5, 5) only touches its corner
    assert path_cost(np.array([[4, 4], [5, 5]]), cost) == INF
    assert path_cost(np.array([[4, 4], [5, 3]]), cost) == pytest.approx(math.sqrt(2))
    assert path_cost(np.array([[0, 0], [0, 12]]), grid(10, 10)) == INF


# -- smoothing ------------------------------------------------------------------------------------

def touched(p, q):
    """Every cell whose closed square meets the segment p → q (integer endpoints), exactly."""
    (y0, x0), (y1, x1) = [[Fraction(int(v)) for v in a] for a in (p, q)]
    out = set()
    half = Fraction(1, 2)
    for r in range(int(min(y0, y1)) - 1, int(max(y0, y1)) + 2):
        for c in range(int(min(x0, x1)) - 1, int(max(x0, x1)) + 2):
            lo, hi = Fraction(0), Fraction(1)
            for a0, a1, centre in ((y0, y1, r), (x0, x1, c)):
                d = a1 - a0
                if d == 0:
                    if not (centre - half <= a0 <= centre + half):
                        lo, hi = Fraction(1), Fraction(0)
                else:
                    t0, t1 = sorted(((centre - half - a0) / d, (centre + half - a0) / d))
                    lo, hi = max(lo, t0), min(hi, t1)
            if lo <= hi:
                out.add((r, c))
    return out


@pytest.mark.parametrize("seed", range(4))
def test_smoothing_crosses_no_impassable_cell_and_keeps_within_the_tolerance(seed):
    cost = rock_grid(seed + 10)
    for tolerance in (0.0, 0.05, 0.3):
        for start, goal in free_pairs(cost, 4, seed):
            r = astar(cost, start, goal)
            if not r.found:
                continue
            points = smooth(r.cells, cost, tolerance)
            assert points.dtype == np.float64 and points.shape[1] == 2
            assert tuple(points[0]) == start and tuple(points[-1]) == goal
            assert len(points) <= len(r.cells)
            for p, q in zip(points[:-1], points[1:]):
                cells = touched(p, q)
                assert all(0 <= a < cost.shape[0] and 0 <= b < cost.shape[1] for a, b in cells)
                assert all(np.isfinite(cost[a, b]) for a, b in cells), (p, q)
            assert path_cost(points, cost) <= (1 + tolerance) * r.cost * (1 + 1e-9)


def test_smoothing_takes_the_straight_line_on_open_ground_and_rounds_a_wall():
    cost = grid(40, 40)
    r = astar(cost, (0, 0), (39, 20))
    points = smooth(r.cells, cost)
    assert points.tolist() == [[0.0, 0.0], [39.0, 20.0]]
    assert path_cost(points, cost) == pytest.approx(math.hypot(39, 20))
    cost[20, 5:] = INF
    r = astar(cost, (10, 30), (30, 30))
    points = smooth(r.cells, cost)
    assert 3 <= len(points) <= 5 and path_cost(points, cost) < r.cost


def test_smoothing_from_an_impassable_start():
    cost = grid(30, 30)
    cost[10:14, 10:14] = INF
    r = astar(cost, (13, 12), (25, 20))
    points = smooth(r.cells, cost)
    assert tuple(points[0]) == (13, 12) and tuple(points[-1]) == (25, 20)
    assert path_cost(points, cost) <= 1.05 * r.cost
    assert path_cost(np.vstack([points[:1], points]), cost) == path_cost(points, cost)   # a repeated start
    assert np.array_equal(smooth(np.vstack([r.cells[:1], r.cells]), cost), points)
    for p, q in zip(points[1:-1], points[2:]):
        assert all(np.isfinite(cost[a, b]) for a, b in touched(p, q))


# -- densify --------------------------------------------------------------------------------------

def test_densify_spacing_keeps_the_vertices():
    points = np.array([[0.0, 0.0], [0.0, 10.0], [0.0, 10.0], [7.0, 14.0], [7.5, 14.0]])
    for step in (0.3, 1.0, 2.5, 100.0):
        out = densify(points, step)
        gaps = np.hypot(*np.diff(out, axis=0).T)
        assert gaps.max() <= step + 1e-12 and gaps.min() > 0
        for v in points:
            assert np.any(np.all(np.isclose(out, v), axis=1))
        assert np.array_equal(out[0], points[0]) and np.array_equal(out[-1], points[-1])
    assert len(densify(points, 2.5)) == 1 + 4 + 4 + 1      # ceil(10/2.5), ceil(8.06/2.5), ceil(.5/2.5)
    assert densify(np.array([[1.0, 2.0]]), 1.0).tolist() == [[1.0, 2.0]]


# -- bad inputs -----------------------------------------------------------------------------------

def test_bad_inputs_raise_value_errors_that_say_what_is_wrong():
    ok = grid(5, 5)
    cases = [
        (lambda: astar(np.zeros((5, 5), np.int8), (0, 0), (1, 1)), "float32"),
        (lambda: astar(ok.astype(np.float64), (0, 0), (1, 1)), "float32"),
        (lambda: astar(ok[0], (0, 0), (1, 1)), "2-D"),
        (lambda: astar(np.ones((0, 5), np.float32), (0, 0), (1, 1)), "empty"),
        (lambda: astar([[1.0]], (0, 0), (0, 0)), "numpy array"),
        (lambda: astar(np.where(np.eye(5, dtype=bool), np.float32(np.nan), ok), (0, 0), (1, 1)), r"cost\[0, 0\]"),
        (lambda: astar(np.where(np.eye(5, dtype=bool), np.float32(0.5), ok), (0, 0), (1, 1)), "≥ 1"),
        (lambda: astar(np.where(np.eye(5, dtype=bool), np.float32(-np.inf), ok), (0, 0), (1, 1)), "≥ 1"),
        (lambda: astar(ok, (0.0, 1.0), (1, 1)), "start must be a .row, col. pair of integers"),
        (lambda: astar(ok, (0, 0), (1, 2, 3)), "goal must be"),
        (lambda: astar(ok, (True, 0), (1, 1)), "start must be"),
        (lambda: smooth(np.array([[0.0, 0.0], [1.0, 1.0]]), ok), "integer"),
        (lambda: smooth(np.zeros((0, 2), int), ok), r"\(N, 2\)"),
        (lambda: smooth(np.array([[0, 0], [1, 1]]), ok, -0.1), "tolerance"),
        (lambda: smooth(np.array([[2, 0], [2, 4]]), np.where(np.eye(5, dtype=bool), INF, ok).astype(np.float32)),
         "impassable"),
        (lambda: densify(np.array([[0.0, 0.0], [1.0, 1.0]]), 0), "step"),
        (lambda: densify(np.array([[0.0, np.nan]]), 1.0), "non-finite"),
        (lambda: path_cost(np.zeros((3, 3)), ok), r"\(N, 2\)"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message):
            call()
