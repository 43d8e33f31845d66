"""How fast the SLAM runs offline, against the duration of the data it eats (real-time factor).

    python bench/slam.py [RECORDING.mcap ...] [--indoor-scans 13631] [--indoor-hz 5] [--config YAML] [--set K=V]

Rows:
- each recording given (default: runs/demo/figure8.mcap if present): its LiDAR scans with its
  wheel odometry, as `sojourn slam run` does; reading the file apart from the SLAM;
- an indoor-scale CARMEN log written here from the planar corridor world of the tests (180
  beams at 1°, 5 scans/s, as the Intel Research Lab log: 13631 scans over 2691 s), the density
  and length Cartographer's figure (2691 s in 179 s, 15×) is for.

The SLAM runs in this process on one core (numpy/OpenCV threads pinned to one), so the figure
is the one-core one the issue asks for.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import cv2  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from sojourn.plugins.slam.slam import Slam2D, SlamConfig, for_files  # noqa: E402
from sojourn.plugins.slam.sources import carmen_scans, mcap_scans  # noqa: E402


def run(records, config: SlamConfig) -> tuple[float, float, Slam2D]:
    slam = Slam2D(for_files(config))
    t = time.perf_counter()
    for r in records:
        slam.add_scan(r.stamp, r.scan, r.odom)
    slam.finish()
    wall = time.perf_counter() - t
    return (records[-1].stamp - records[0].stamp) * 1e-9, wall, slam


def indoor_log(path: Path, scans: int, hz: float = 5.0) -> None:
    """A long CARMEN log around the corridor world: laps until ``scans`` scans at ``hz``, 0.3 m/s."""
    from planar_world import World, compose, drifting_odometry, loop_path

    world, rng = World(0), np.random.default_rng(0)
    lap = 41.4                                        # m around the corridor's centre line
    laps = scans / hz * 0.3 / lap
    truth = loop_path(scans, laps=laps)
    odom = drifting_odometry(truth, 0.01, 1.02)
    beams = np.deg2rad(np.arange(180) - 90.0)
    with path.open("w") as f:
        for i, (t, o) in enumerate(zip(truth, odom)):
            sensor = compose(t, np.array([0.1, 0.0, 0.0]))
            ranges = world.cast(sensor[:2], beams + sensor[2], 30.0)
            ranges = np.where(np.isfinite(ranges), ranges + rng.normal(0, 0.02, ranges.shape), 81.9)
            laser = compose(o, np.array([0.1, 0.0, 0.0]))
            stamp = i / hz
            f.write(f"FLASER 180 {' '.join(f'{r:.2f}' for r in ranges)} {laser[0]:.4f} {laser[1]:.4f} "
                    f"{laser[2]:.5f} {o[0]:.4f} {o[1]:.4f} {o[2]:.5f} {stamp:.3f} bench {stamp:.3f}\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recordings", nargs="*", type=Path)
    ap.add_argument("--indoor-scans", type=int, default=13631, help="scans in the indoor-scale log (0: skip)")
    ap.add_argument("--indoor-hz", type=float, default=5.0, help="its scan rate (the Intel log's 5; 10 for a "
                    "10 Hz scanner: twice the scans over the same drive)")
    ap.add_argument("--config", metavar="YAML", help="SLAM settings for both (e.g. plugins/slam/indoor.yaml for the log)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a SLAM setting for both")
    a = ap.parse_args()
    cv2.setNumThreads(1)
    recordings = a.recordings or [p for p in [ROOT / "runs/demo/figure8.mcap"] if p.exists()]
    from sojourn.plugins.slam.cli import load_config
    config = load_config(a.config, a.set)
    rows = []
    for rec in recordings:
        t = time.perf_counter()
        records = list(mcap_scans(rec, config.scan))
        read = time.perf_counter() - t
        duration, wall, slam = run(records, config)
        rows.append((rec.name, len(records), len(slam.nodes), slam.stats.loop_closures, duration, read, wall))
    if a.indoor_scans:
        with tempfile.TemporaryDirectory() as tmp:
            log = Path(tmp) / "indoor.clf"
            indoor_log(log, a.indoor_scans, a.indoor_hz)
            indoor = load_config(a.config, ["scan.max_range=30", *a.set])
            t = time.perf_counter()
            records = list(carmen_scans(log, indoor.scan))
            read = time.perf_counter() - t
            duration, wall, slam = run(records, indoor)
            rows.append(("indoor-scale CARMEN log", len(records), len(slam.nodes), slam.stats.loop_closures,
                         duration, read, wall))
    print(f"{'input':28} {'scans':>6} {'added':>6} {'loops':>6} {'data s':>8} {'read s':>7} {'SLAM s':>7} "
          f"{'x real time':>11}")
    for name, n, added, loops, duration, read, wall in rows:
        print(f"{name:28} {n:6d} {added:6d} {loops:6d} {duration:8.1f} {read:7.1f} {wall:7.1f} {duration / wall:11.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
