"""Global planner benchmark: ms per plan (A* search, then line-of-sight smoothing and resampling) on
600 × 600 cost grids (60 × 60 m at 0.1 m), with the numba compile time and the unreachable goal.

    .venv/bin/python bench/planner.py            # 3 layouts × 12 start–goal pairs × 3 runs, ~1 min
    .venv/bin/python bench/planner.py --quick    # 3 layouts × 4 pairs × 1 run, no cold compile

Layouts (seeded): round rocks of 0.3–5 m across (log-uniform, so mostly small), inflated as the
hazard map does: impassable within the rover's radius (0.35 m) of a rock, then a cost decaying over
1 m, mapped to a cost per metre as the planner does (1 + 4 × raw/98); about 15 % of the area in
unknown blobs at the planner's unknown cost (1.5), rocks there unseen. Three densities, rising.
Start and goal: passable cells 15–60 m apart in the same connected region. Each plan is run
``--repeat`` times and its median kept; the table gives the median, p95 and max over the plans.

Unreachable goals: a goal sealed in a ring of rock (found by the flood fill from the goal, before
any search), and the map cut by a wall with the goal on the far side, where the search exhausts
the start's side (on the densest layout, and on open ground: the worst case).

Compile: a fresh interpreter with an empty numba cache (cold) and again with that cache (warm);
``first call`` is the first astar + smooth + densify + path_cost, on a small grid.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np  # noqa: E402
from scipy import ndimage  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sojourn.plugins.planner.search import astar  # noqa: E402
from sojourn.plugins.planner.smooth import densify, path_cost, smooth  # noqa: E402

SIZE, RES = 600, 0.1                 # cells, m per cell
ROVER_R, DECAY_M = 0.35, 1.0         # inflation radius, width of the decaying cost band (m)
COST_WEIGHT, UNKNOWN_COST = 4.0, 1.5
TOLERANCE, SPACING_M = 0.05, 0.25
LAYOUTS = [("sparse", 1, 120), ("moderate", 2, 250), ("dense", 3, 400)]   # name, seed, rocks


def rock_field(seed: int, rocks: int) -> np.ndarray:
    """The cost grid (float32, per cell length) of a seeded layout."""
    rng = np.random.default_rng(seed)
    rock = np.zeros((SIZE, SIZE), bool)
    radii = np.exp(rng.uniform(np.log(0.15), np.log(2.5), rocks)) / RES
    centres = rng.uniform(0, SIZE, (rocks, 2))
    for (cy, cx), r in zip(centres, radii):
        r0, r1 = max(int(cy - r) - 1, 0), min(int(cy + r) + 2, SIZE)
        c0, c1 = max(int(cx - r) - 1, 0), min(int(cx + r) + 2, SIZE)
        yy, xx = np.mgrid[r0:r1, c0:c1]
        rock[r0:r1, c0:c1] |= np.hypot(yy + 0.5 - cy, xx + 0.5 - cx) <= r
    d = ndimage.distance_transform_edt(~rock) * RES
    raw = np.where(d <= ROVER_R, 99.0, np.where(d <= ROVER_R + DECAY_M,
                                                 98.0 * np.exp(-3.0 * (d - ROVER_R) / DECAY_M), 0.0))
    cost = np.where(raw >= 99, np.inf, 1.0 + COST_WEIGHT * np.minimum(raw, 98.0) / 98.0)
    blobs = ndimage.gaussian_filter(rng.standard_normal((SIZE, SIZE)), 4.0 / RES)   # blobs of metres
    unknown = blobs > np.quantile(blobs, 0.85)
    cost[unknown] = UNKNOWN_COST
    return cost.astype(np.float32)


def pairs(cost: np.ndarray, n: int, seed: int) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """``n`` start–goal pairs of passable cells, 15–60 m apart, connected."""
    labels, _ = ndimage.label(np.isfinite(cost))          # 4-connected, as the search's moves are
    rng = np.random.default_rng(seed)
    free = np.argwhere(labels > 0)
    out = []
    while len(out) < n:
        s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
        if labels[tuple(s)] == labels[tuple(g)] and 15.0 <= np.hypot(*(s - g)) * RES <= 60.0:
            out.append((tuple(int(v) for v in s), tuple(int(v) for v in g)))
    return out


def plan(cost, start, goal):
    """(search ms, smoothing ms, CPU ms of both, result, smoothed points)."""
    cpu = time.thread_time()
    t = time.perf_counter()
    result = astar(cost, start, goal)
    t1 = time.perf_counter()
    points = None
    if result.found:
        points = densify(smooth(result.cells, cost, TOLERANCE), SPACING_M / RES)
    t2 = time.perf_counter()
    return (t1 - t) * 1e3, (t2 - t1) * 1e3, (time.thread_time() - cpu) * 1e3, result, points


def stats(v) -> str:
    return f"{np.median(v):6.1f} {np.percentile(v, 95):6.1f} {np.max(v):6.1f}"


COMPILE = """
import time, numpy as np
t, cpu = time.perf_counter(), time.process_time()
from sojourn.plugins.planner.search import astar
from sojourn.plugins.planner.smooth import densify, path_cost, smooth
t1, cpu1 = time.perf_counter(), time.process_time()
c = np.ones((40, 40), np.float32); c[20, 5:35] = np.inf
r = astar(c, (2, 2), (38, 30)); p = densify(smooth(r.cells, c), 2.5); path_cost(p, c)
t2, cpu2 = time.perf_counter(), time.process_time()
r = astar(c, (2, 2), (38, 30)); p = densify(smooth(r.cells, c), 2.5); path_cost(p, c)
print(t1 - t, cpu1 - cpu, t2 - t1, cpu2 - cpu1, (time.perf_counter() - t2) * 1e3)
"""


def compile_times(cold: bool) -> list[tuple[str, float, float, float, float, float]]:
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for name in (["cold (empty cache)"] if cold else []) + ["warm (cache on disk)"]:
            if not cold:
                subprocess.run([sys.executable, "-c", COMPILE], env=env, check=True, capture_output=True)
            out = subprocess.run([sys.executable, "-c", COMPILE], env=env, check=True, capture_output=True, text=True)
            rows.append((name, *(float(v) for v in out.stdout.split())))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pairs", type=int, default=12, help="start–goal pairs per layout")
    ap.add_argument("--repeat", type=int, default=3, help="runs per plan (the median is kept)")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    if a.quick:
        a.pairs, a.repeat = 4, 1

    compiled = compile_times(cold=not a.quick)
    plan(np.ones((SIZE, SIZE), np.float32), (5, 5), (500, 500))      # load the kernels before timing

    print(f"planner: {SIZE}×{SIZE} cells at {RES} m ({SIZE * RES:.0f} × {SIZE * RES:.0f} m), {a.pairs} start–goal "
          f"pairs 15–60 m apart per layout, median of {a.repeat} run(s) per plan; ms")
    print(f"{'layout':10} {'rocks':>5} {'lethal%':>7} {'unkn%':>5} {'expanded':>8} "
          f"{'search med p95 max':>20} {'smooth med p95 max':>20} {'total med p95 max':>20} "
          f"{'cpu med p95 max':>20} {'kept':>4} {'m':>5} {'cost+%':>6}")
    all_search, all_smooth, all_total, all_cpu = [], [], [], []
    dense = None
    for name, seed, rocks in LAYOUTS:
        cost = rock_field(seed, rocks)
        dense = cost
        search_ms, smooth_ms, total_ms, cpu_ms, expanded, kept, metres, raised = [], [], [], [], [], [], [], []
        for start, goal in pairs(cost, a.pairs, seed + 100):
            runs = [plan(cost, start, goal) for _ in range(a.repeat)]
            s = float(np.median([r[0] for r in runs]))
            m = float(np.median([r[1] for r in runs]))
            result, points = runs[0][3], runs[0][4]
            assert result.found, (name, start, goal, result.reason)
            search_ms.append(s)
            smooth_ms.append(m)
            total_ms.append(float(np.median([r[0] + r[1] for r in runs])))
            cpu_ms.append(float(np.median([r[2] for r in runs])))
            expanded.append(result.expanded)
            kept.append(len(smooth(result.cells, cost, TOLERANCE)))
            metres.append(float(np.hypot(*np.diff(points, axis=0).T).sum() * RES))
            raised.append(100 * (path_cost(points, cost) / result.cost - 1))
        all_search += search_ms
        all_smooth += smooth_ms
        all_total += total_ms
        all_cpu += cpu_ms
        lethal = 100 * np.mean(~np.isfinite(cost))
        unknown = 100 * np.mean(cost == np.float32(UNKNOWN_COST))
        print(f"{name:10} {rocks:5d} {lethal:7.1f} {unknown:5.1f} {int(np.median(expanded)):8d} "
              f"{stats(search_ms):>20} {stats(smooth_ms):>20} {stats(total_ms):>20} {stats(cpu_ms):>20} "
              f"{int(np.median(kept)):4d} {np.median(metres):5.1f} {np.median(raised):6.2f}")
    print(f"{'all':10} {'':5} {'':7} {'':5} {'':8} {stats(all_search):>20} {stats(all_smooth):>20} "
          f"{stats(all_total):>20} {stats(all_cpu):>20}")
    print("(wall ms but cpu: the thread's CPU time, without what a busy machine's preemption adds; expanded,\n"
          " kept points, path length and the smoothed path's cost over the search's are medians over the plans)")

    print("\nunreachable goal")
    print(f"{'case':46} {'expanded':>8} {'ms':>7} {'cpu ms':>7}")
    sealed = dense.copy()
    free = np.argwhere(np.isfinite(sealed))
    goal = tuple(int(v) for v in free[len(free) // 2])
    yy, xx = np.mgrid[:SIZE, :SIZE]
    ring = np.abs(np.hypot(yy - goal[0], xx - goal[1]) - 12) < 1.5
    sealed[ring] = np.inf
    start = next(tuple(int(v) for v in p) for p in free
                 if np.hypot(*(p - goal)) > 300 and np.isfinite(sealed[tuple(p)]))
    wall_dense = dense.copy()
    wall_dense[:, 450] = np.inf
    wall_open = np.ones((SIZE, SIZE), np.float32)
    wall_open[:, 450] = np.inf
    far = next((r, 500) for r in range(SIZE) if np.isfinite(dense[r, 500]))
    near = next((r, 50) for r in range(SIZE) if np.isfinite(dense[r, 50]))
    for case, cost, s, g in [("goal sealed in a ring of rock (dense)", sealed, start, goal),
                             ("wall at 3/4, goal beyond it (dense)", wall_dense, near, far),
                             ("wall at 3/4, goal beyond it (open ground)", wall_open, (300, 50), (300, 500))]:
        runs = [plan(cost, s, g) for _ in range(max(a.repeat, 3))]
        assert not runs[0][3].found and runs[0][3].reason.startswith("no path"), runs[0][3]
        print(f"{case:46} {runs[0][3].expanded:8d} {np.median([r[0] for r in runs]):7.1f} "
              f"{np.median([r[2] for r in runs]):7.1f}")

    print("\nnumba compile, in a fresh interpreter: import, first call (small grid), second call")
    print(f"{'cache':22} {'import s':>8} {'cpu s':>6} {'first call s':>12} {'cpu s':>6} {'again ms':>9}")
    for name, imp, imp_cpu, first, first_cpu, again in compiled:
        print(f"{name:22} {imp:8.2f} {imp_cpu:6.2f} {first:12.2f} {first_cpu:6.2f} {again:9.2f}")


if __name__ == "__main__":
    main()
