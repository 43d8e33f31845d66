"""Top view of a recorded drive: the rock field, the ground truth and the wheel odometry.

    python -m sojourn.plugins.mars_world.plot RUN.mcap -o RUN.png [--world default]

The odometry is drawn in the world frame through the ground-truth pose at its first sample (the
odom frame starts where the rover starts, REP-105), so the gap between the lines is the drift.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from sojourn.core.recording import read_messages
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.mars_world.world import build_meshes, load_world


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2D points (Andrew's monotone chain), as a closed polygon."""
    pts = sorted(map(tuple, np.round(points, 4)))
    if len(pts) < 3:
        return np.array(pts)

    def turn(o, a, b) -> float:  # z of (a - o) × (b - o): > 0 for a left turn
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]
    hull = half(pts) + half(reversed(pts))
    return np.array(hull + hull[:1])


def draw_rocks(ax, world: str = "default") -> None:
    """Fill each rock of the world's field on matplotlib axes ``ax`` (world frame, top view)."""
    for mesh in build_meshes(load_world(world)):
        if mesh.name == "ground":
            continue
        hull = _hull(mesh.vertices[:, :2])
        ax.fill(hull[:, 0], hull[:, 1], color="#b5651d", alpha=0.55, lw=0)


def _track(path: str | Path, key_suffix: str) -> tuple[np.ndarray, np.ndarray]:
    """Stamps (ns) and (x, y, yaw) of the Odometry messages on the key ending in key_suffix."""
    stamps, poses = [], []
    for key, _type, _t, msg in read_messages(path):
        if key.endswith(key_suffix) and hasattr(msg, "child_frame_id"):
            p = msg.pose.pose
            stamps.append(msg.header.stamp)
            poses.append((p.position.x, p.position.y, p.orientation.yaw()))
    return np.array(stamps, dtype=np.int64), np.array(poses).reshape(-1, 3)


def plot_run(recording: str | Path, out: str | Path, world: str = "default") -> dict[str, float]:
    """Write the PNG; return the drift figures (mean and final ‖ground truth − odometry‖, m)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_gt, gt = _track(recording, "/ground_truth")
    t_od, od = _track(recording, "/odom")
    if len(gt) == 0 or len(od) == 0:
        raise ValueError(f"{recording}: needs Odometry on */ground_truth and */odom")
    # odom -> world: the ground truth where the odometry started.
    i0 = min(np.searchsorted(t_gt, t_od[0]), len(gt) - 1)
    start = RigidTransform.from_pose2d(*gt[i0])
    od_xy = start.apply(np.column_stack([od[:, 0], od[:, 1], np.zeros(len(od))]))[:, :2]
    gt_at = np.column_stack([np.interp(t_od, t_gt, gt[:, k]) for k in (0, 1)])
    err = np.hypot(*(gt_at - od_xy).T)

    fig, ax = plt.subplots(figsize=(9, 7), dpi=110)
    draw_rocks(ax, world)
    ax.plot(gt[:, 0], gt[:, 1], color="black", lw=1.6, label="ground truth")
    ax.plot(od_xy[:, 0], od_xy[:, 1], color="tab:red", lw=1.2, ls="--", label="wheel odometry")
    ax.plot(*gt[0, :2], "go", label="start")
    ax.set_aspect("equal")
    pad = 3.0
    lo, hi = np.minimum(gt[:, :2].min(0), od_xy.min(0)) - pad, np.maximum(gt[:, :2].max(0), od_xy.max(0)) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    dist = float(np.sum(np.hypot(*np.diff(gt[:, :2], axis=0).T)))
    ax.set_title(f"{Path(recording).name}: {dist:.1f} m driven, odometry error mean {err.mean():.2f} m, "
                 f"final {err[-1]:.2f} m")
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return {"distance_m": dist, "mean_error_m": float(err.mean()), "final_error_m": float(err[-1])}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--world", default="default")
    a = ap.parse_args(argv)
    try:
        figures = plot_run(a.recording, a.output, a.world)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"wrote {a.output}: {figures['distance_m']:.1f} m driven, wheel odometry error "
          f"mean {figures['mean_error_m']:.2f} m, final {figures['final_error_m']:.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
