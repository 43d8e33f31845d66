"""Does a biased odometry bend the SLAM's map? An office floor (tests/planar_world.py's ``office``: a
ring corridor round a 40 × 12 m block, rooms with doorways along it) driven once round its 102 m
loop with an odometry whose heading drifts ``--bias`` degrees per metre and whose distance is
``--scale`` long, on several seeds (the rooms' doorways and furniture, the range noise):

    .venv/bin/python bench/slam_bending.py                       # 5 seeds, 0.3°/m, +3 %
    .venv/bin/python bench/slam_bending.py --seeds 3 --set local.rotation_weight=0

Per seed: loop closures; the trajectory's error against the truth in the start frame (the map's
origin is the first scan's pose, which is the truth's start here), mean and max, and after an SE(2)
fit (what a rotation of the whole solution about its start hides); and how straight the corridor's
long walls come out in the map: each wall's mapped position in 0.5 m bins along its central 30 m,
a straight line fitted to them, the largest bin's deviation from it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from planar_world import BEAMS, OFFICE_BOX, drifting_odometry, office_loop, scan_at  # noqa: E402
from sojourn.plugins.slam.scan import Scan  # noqa: E402
from sojourn.plugins.slam.slam import Slam2D, SlamConfig  # noqa: E402

LENGTH, WIDTH, CORRIDOR = OFFICE_BOX[2], OFFICE_BOX[3], 2.0
MOUNT = np.array([0.2, 0.0, 0.0])


def drive(config: SlamConfig, seed: int, bias_deg_per_m: float, scale: float, max_range: float = 30.0):
    """The SLAM after one lap (and a bit, to close the loop), the truth at its nodes, the building's
    pose in the map."""
    world, path, truth, building = office_loop(seed)
    rng = np.random.default_rng(seed)
    odom = drifting_odometry(truth, math.radians(bias_deg_per_m), scale)
    slam = Slam2D(config)
    for i, (p, o) in enumerate(zip(path, odom)):
        ranges = scan_at(world, p, rng, mount=MOUNT, sigma=0.01, max_range=max_range)
        slam.add_scan(i * 100_000_000, Scan.from_ranges(ranges, BEAMS, slam.config.scan, MOUNT), o)
    stamps, poses = slam.trajectory()
    return slam, poses, truth[(stamps // 100_000_000).astype(int)], building


def se2_aligned(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """est's positions moved by the rigid motion that fits them best to truth (Umeyama, no scale)."""
    a, b = est[:, :2] - est[:, :2].mean(0), truth[:, :2] - truth[:, :2].mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt))])
    r = (u @ d @ vt).T
    return (r @ a.T).T + truth[:, :2].mean(0)


def wall_deviation(grid, building: np.ndarray, y_wall: float, x_range=(LENGTH / 2 - 15, LENGTH / 2 + 15), band: float = 0.6,
                   bin_m: float = 0.5) -> float:
    """The largest deviation (m) of a wall's mapped position from a straight line: the map's cells
    taken into the building's frame (``building``: its pose in the map), where the wall is y =
    ``y_wall``; per bin along x, the occupancy-weighted mean y of the occupied cells within ``band``."""
    occupied = grid.logodds > 0.5
    rows, cols = np.nonzero(occupied)
    xy = grid.origin + (np.column_stack([cols, rows]) + 0.5) * grid.res
    b = building                                               # map → the building's frame
    c, s = math.cos(b[2]), math.sin(b[2])
    xy = (xy - b[:2]) @ np.array([[c, -s], [s, c]])
    w = grid.logodds[rows, cols]
    keep = (np.abs(xy[:, 1] - y_wall) < band) & (xy[:, 0] >= x_range[0]) & (xy[:, 0] <= x_range[1])
    xy, w = xy[keep], w[keep]
    edges = np.arange(x_range[0], x_range[1] + 1e-9, bin_m)
    centres, ys = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (xy[:, 0] >= lo) & (xy[:, 0] < hi)
        if m.sum() >= 3:
            centres.append(xy[m, 0] @ w[m] / w[m].sum())
            ys.append(xy[m, 1] @ w[m] / w[m].sum())
    if len(centres) < 0.8 * (len(edges) - 1):
        return math.nan                       # the wall is not in the map where it should be
    fit = np.polyfit(centres, ys, 1)
    return float(np.max(np.abs(np.polyval(fit, centres) - ys)))


def score(config: SlamConfig, seed: int, bias: float, scale: float) -> dict:
    t = time.perf_counter()
    slam, poses, truth, building = drive(config, seed, bias, scale)
    wall = time.perf_counter() - t
    err = np.hypot(*(poses[:, :2] - truth[:, :2]).T)
    aligned = np.hypot(*(se2_aligned(poses, truth) - truth[:, :2]).T)
    grid = slam.build_map()
    h = CORRIDOR / 2
    walls = [wall_deviation(grid, building, y) for y in (h, WIDTH - h)]     # the block's two long walls
    return {"seed": seed, "first": poses[0], "loops": slam.stats.loop_closures, "nodes": len(slam.nodes), "mean": err.mean(),
            "max": err.max(), "aligned": aligned.mean(), "wall": max(walls), "heading_end":
            math.degrees(abs(math.remainder(poses[-1, 2] - truth[-1, 2], math.tau))), "time": wall}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--bias", type=float, default=0.3, help="odometry heading drift, degrees per m")
    ap.add_argument("--scale", type=float, default=1.03, help="odometry distance scale")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a SLAM setting")
    a = ap.parse_args()
    from sojourn.plugins.slam.cli import load_config
    config = load_config(None, a.set)
    print(f"office loop 102 m, odometry {a.bias}°/m heading drift, scale {a.scale}; settings {a.set or 'defaults'}")
    print(f"{'seed':>4} {'loops':>6} {'nodes':>6} {'start-frame mean':>17} {'max':>7} {'SE(2)-fit mean':>15} "
          f"{'wall dev':>9} {'heading end':>12} {'time s':>7}")
    rows = [score(config, seed, a.bias, a.scale) for seed in range(a.seeds)]
    for r in rows:
        print(f"{r['seed']:4d} {r['loops']:6d} {r['nodes']:6d} {r['mean']:17.3f} {r['max']:7.3f} {r['aligned']:15.3f} "
              f"{r['wall']:9.3f} {r['heading_end']:11.2f}° {r['time']:7.1f}")
    for k in ("mean", "max", "aligned", "wall"):
        v = np.array([r[k] for r in rows])
        print(f"{k:>8}: mean {np.nanmean(v):.3f}  σ {np.nanstd(v):.3f}  worst {np.nanmax(v):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
