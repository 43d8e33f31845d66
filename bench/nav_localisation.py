"""The SLAM's settings compared on navigation recordings: each recording's scans and odometry run
through `sojourn slam run` once per setting, the optimised trajectory read at the end of every goal
and compared with the ground truth there, beside the arrival error the live run recorded and the
error of the SLAM's odometry alone (its prior, laid in the map from the SLAM's first pose). The
offline trajectory is the one optimised after the whole run, so a loop closed after a goal also
corrects the pose at that goal: it bounds from below what the live estimate could have been.

    .venv/bin/python bench/nav_localisation.py runs/demo/nav/navigate.mcap
    .venv/bin/python bench/nav_localisation.py runs/bench_nav/*.mcap --variant 'no scale=odometry_scale.estimate=false'
    .venv/bin/python bench/nav_localisation.py runs/bench_nav/*.mcap --launch launch/navigate.yaml \
        --variant 'closures=loop_closure.enabled=true'

Every variant starts from the SLAM settings and the odometry of the launch file's `slam` plugin
(--launch, navigate_lidar.yaml by default); `--variant NAME=K=V[,K=V]` adds one.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ROOT = Path(__file__).resolve().parents[1]


def launch_slam(launch: Path, namespace: str = "rover") -> tuple[dict, str]:
    """The launch file's `slam` plugin: its SLAM settings and the odometry key it reads."""
    import yaml
    doc = yaml.safe_load(launch.read_text())
    [slam] = [p for p in doc["plugins"] if p.get("plugin") == "slam"]
    odom = slam.get("remap", {}).get("odom", "odom")
    return slam.get("params", {}).get("slam", {}), f"{namespace}/{odom}"


def trajectory(recording: Path, config: Path, odom: str, settings: list[str], out: Path) -> tuple[np.ndarray, np.ndarray]:
    """The SLAM's optimised poses (x, y, θ) in map at its scans' stamps."""
    args = [a for s in settings for a in ("--set", s)]
    subprocess.run([sys.executable, "-m", "sojourn.core.cli", "slam", "run", str(recording), "-o", str(out),
                    "--config", str(config), "--odom", odom, *args], check=True, stdout=subprocess.DEVNULL)
    from sojourn.plugins.evaluator import Trajectory
    tum = Trajectory.from_tum(out / "trajectory.tum")
    return tum.stamps, np.column_stack([tum.positions[:, :2], tum.yaw])


def prior_at(recording: Path, odom: str, first_stamp: int, first_pose: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """The odometry alone at ``ends`` (x, y in map): its motion since the SLAM's first scan, from
    the SLAM's first pose."""
    from sojourn.plugins.slam.pose_graph import between, compose
    from sojourn.plugins.slam.sources import read_odometry

    track = read_odometry(recording, odom)
    lo, hi = int(track.stamps[0]), int(track.stamps[-1])
    start = track.at(int(np.clip(first_stamp, lo, hi)))
    return np.array([compose(first_pose, between(start, track.at(int(np.clip(t, lo, hi)))))[:2] for t in ends])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recordings", nargs="+", type=Path)
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=K=V[,K=V]")
    ap.add_argument("--launch", type=Path, default=ROOT / "launch" / "navigate_lidar.yaml")
    a = ap.parse_args()
    import yaml
    settings, odom = launch_slam(a.launch)
    variants = {a.launch.stem: []}
    for v in a.variant:
        name, _, sets = v.partition("=")
        variants[name] = sets.split(",")
    from sojourn.plugins.navigator.report import NavRun
    print(f"{'recording':<14}{'setting':<22}{'arrival error at each goal [m]':<48}{'mean':>7}{'max':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        config = Path(tmp) / "slam.yaml"
        config.write_text(yaml.safe_dump(settings))
        for rec in a.recordings:
            run = NavRun.read(rec)
            goals = run.goals()
            ends = np.array([g.end_ns for g in goals])
            truth = run.truth.at(ends).positions[:, :2]          # in map
            rows = {"live (recorded)": np.array([g.arrival_error_m for g in goals])}
            for name, extra in variants.items():
                stamps, poses = trajectory(rec, config, odom, extra, Path(tmp) / f"{rec.stem}-{len(rows)}")
                if len(rows) == 1:
                    prior = prior_at(rec, odom, int(stamps[0]), poses[0], ends)
                    rows[f"{odom.split('/', 1)[-1]} alone"] = np.hypot(*(prior - truth).T)
                est = np.column_stack([np.interp(ends, stamps, poses[:, 0]), np.interp(ends, stamps, poses[:, 1])])
                rows[name] = np.hypot(*(est - truth).T)
            for name, e in rows.items():
                cells = " ".join(f"{v:.3f}" for v in e)
                print(f"{rec.stem:<14}{name:<22}{cells:<48}{np.nanmean(e):>7.3f}{np.nanmax(e):>7.3f}", flush=True)


if __name__ == "__main__":
    main()
