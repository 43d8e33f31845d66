"""The SLAM's settings compared on navigation recordings: each recording's scans and odometry run
through `sojourn slam run` once per setting, the optimised trajectory read at the end of every goal
and compared with the ground truth there, beside the arrival error the live run recorded. The
offline trajectory is the one optimised after the whole run, so a loop closed after a goal also
corrects the pose at that goal: it bounds from below what the live estimate could have been.

    .venv/bin/python bench/nav_localisation.py runs/demo/nav/navigate.mcap
    .venv/bin/python bench/nav_localisation.py runs/bench_nav/*.mcap --variant 'no scale=odometry_scale.estimate=false'

Every variant starts from navigate_lidar.yaml's SLAM settings (BASE); `--variant NAME=K=V[,K=V]` adds one.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: navigate_lidar.yaml's slam settings.
BASE = ["local.refine_towards=odometry", "local.rotation_weight=200", "local.translation_weight=5",
        "local.prior_distance_weight=1.0", "odometry_scale.estimate=true", "submaps.grid.hit_margin=0.2"]
VARIANTS = {"navigate_lidar": [], "without the scale": ["odometry_scale.estimate=false"]}


def trajectory(recording: Path, settings: list[str], out: Path) -> tuple[np.ndarray, np.ndarray]:
    args = [a for s in settings for a in ("--set", s)]
    subprocess.run([sys.executable, "-m", "sojourn.core.cli", "slam", "run", str(recording), "-o", str(out), *args],
                   check=True, stdout=subprocess.DEVNULL)
    tum = np.loadtxt(out / "trajectory.tum", ndmin=2)
    return (tum[:, 0] * 1e9).astype(np.int64), tum[:, 1:3]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recordings", nargs="+", type=Path)
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=K=V[,K=V]")
    ap.add_argument("--no-defaults", action="store_true", help="only navigate_lidar's setting and the --variant ones")
    a = ap.parse_args()
    variants = {"navigate_lidar": []} if a.no_defaults else dict(VARIANTS)
    for v in a.variant:
        name, _, sets = v.partition("=")
        variants[name] = sets.split(",")
    from sojourn.plugins.navigator.report import NavRun
    print(f"{'recording':<14}{'setting':<22}{'arrival error at each goal [m]':<48}{'mean':>7}{'max':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        for rec in a.recordings:
            run = NavRun.read(rec)
            goals = run.goals()
            ends = np.array([g.end_ns for g in goals])
            truth = run.truth.at(ends).positions[:, :2]          # in map
            rows = {"live (recorded)": np.array([g.arrival_error_m for g in goals])}
            for name, extra in variants.items():
                stamps, xy = trajectory(rec, BASE + extra, Path(tmp) / f"{rec.stem}-{len(rows)}")
                est = np.column_stack([np.interp(ends, stamps, xy[:, 0]), np.interp(ends, stamps, xy[:, 1])])
                rows[name] = np.hypot(*(est - truth).T)
            for name, e in rows.items():
                cells = " ".join(f"{v:.3f}" for v in e)
                print(f"{rec.stem:<14}{name:<22}{cells:<48}{np.nanmean(e):>7.3f}{np.nanmax(e):>7.3f}", flush=True)


if __name__ == "__main__":
    main()
