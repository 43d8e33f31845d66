"""Does a biased odometry bend the SLAM's map? An office floor (tests/planar_world.py's ``office``: a
ring corridor round a 40 × 12 m block, rooms with doorways along it) driven once round its 102 m
loop with an odometry whose heading drifts ``--bias`` degrees per metre and whose distance is
``--scale`` long, on several seeds (the rooms' doorways and furniture, the range noise):

    .venv/bin/python bench/slam_bending.py                       # 5 seeds, 0.3°/m, +3 %
    .venv/bin/python bench/slam_bending.py --seeds 3 --set local.rotation_weight=0
    .venv/bin/python bench/slam_bending.py --config plugins/slam/indoor.yaml     # the building settings

Per seed: loop closures; the trajectory's error against the truth in the start frame (the map's
origin is the first scan's pose, which is the truth's start here), mean and max, and after an SE(2)
fit (what a rotation of the whole solution about its start hides); and how straight the corridor's
long walls come out in the map: each wall's mapped position in 0.5 m bins along its central 30 m,
a straight line fitted to them, the largest bin's deviation from it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from planar_world import office_slam  # noqa: E402

def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=0, help="seeds FIRST..FIRST+N-1")
    ap.add_argument("--bias", type=float, default=0.3, help="odometry heading drift, degrees per m")
    ap.add_argument("--scale", type=float, default=1.03, help="odometry distance scale")
    ap.add_argument("--config", metavar="YAML", help="SLAM settings file (e.g. plugins/slam/indoor.yaml)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a SLAM setting")
    a = ap.parse_args()
    from sojourn.plugins.slam.cli import load_config
    config = load_config(a.config, a.set)
    settings = ([a.config] if a.config else []) + a.set
    print(f"office loop 102 m, odometry {a.bias}°/m heading drift, scale {a.scale}; settings {settings or 'defaults'}")
    print(f"{'seed':>4} {'loops':>6} {'nodes':>6} {'start-frame mean':>17} {'max':>7} {'SE(2)-fit mean':>15} "
          f"{'wall dev':>9} {'heading end':>12} {'time s':>7}")
    rows = [office_slam(config, seed, a.bias, a.scale) for seed in range(a.first_seed, a.first_seed + a.seeds)]
    for r in rows:
        print(f"{r['seed']:4d} {r['loops']:6d} {r['nodes']:6d} {r['mean']:17.3f} {r['max']:7.3f} {r['aligned']:15.3f} "
              f"{r['wall']:9.3f} {r['heading_end']:11.2f}° {r['time']:7.1f}")
    for k in ("mean", "max", "aligned", "wall"):
        v = np.array([r[k] for r in rows])
        print(f"{k:>8}: mean {np.nanmean(v):.3f}  σ {np.nanstd(v):.3f}  worst {np.nanmax(v):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
