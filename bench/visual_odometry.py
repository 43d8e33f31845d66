"""Stereo visual odometry on the figure-eight: drift, position error against ground truth, and ms
per frame, next to the wheel odometry of the same recording.

    .venv/bin/python bench/visual_odometry.py                       # runs/demo/figure8.mcap, ~3 min
    .venv/bin/python bench/visual_odometry.py --plot docs/images/visual_odometry_figure8.png
    .venv/bin/python bench/visual_odometry.py --frames 100          # the first 50 s only
    .venv/bin/python bench/visual_odometry.py --cache /tmp/vo_pairs # keep the renders for a re-run

The recording's stereo images are too sparse (its sensors could not keep up with the unpaced
physics: 0.1 Hz), so the pairs are rendered here, offline, with the stereo camera's own renderer
(default params: 424×400, noise σ 1) at the ground-truth pose (``rover/ground_truth``, interpolated)
every 1/camera_hz seconds of sim time, camera_hz being launch/record_figure8.yaml's. Both estimates
and the ground truth are expressed from their own start pose (no fitting); the error is the
distance in the x–y plane. Drift is the final error over the distance driven. ms/frame times
``StereoOdometry.process_frame`` alone (rendering apart), with OpenCV on one thread: the rate it
sustains live on one core is 1000 / that.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sojourn.core.recording import read_messages  # noqa: E402
from sojourn.core.transforms import RigidTransform  # noqa: E402
from sojourn.plugins.visual_odometry import StereoOdometry, StereoRig, VoConfig  # noqa: E402


def pose_of(msg) -> RigidTransform:
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return RigidTransform(np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w]))


def trajectory(path: Path, key: str) -> tuple[np.ndarray, list[RigidTransform]]:
    stamps, poses = [], []
    for _, _, _, msg in read_messages(path, [key]):
        if stamps and msg.header.stamp <= stamps[-1]:
            continue
        stamps.append(msg.header.stamp)
        poses.append(pose_of(msg))
    if not stamps:
        raise SystemExit(f"{path} has no messages on {key}")
    return np.array(stamps, dtype=np.int64), poses


def at(stamps: np.ndarray, poses: list[RigidTransform], t: int) -> RigidTransform:
    """The pose at ``t``, interpolated between the two samples around it."""
    i = int(np.clip(np.searchsorted(stamps, t), 1, len(stamps) - 1))
    f = (t - stamps[i - 1]) / max(1, stamps[i] - stamps[i - 1])
    return poses[i - 1].interpolate(poses[i], float(np.clip(f, 0.0, 1.0)))


def errors(truth: list[RigidTransform], estimate: list[RigidTransform]) -> np.ndarray:
    """x–y distance between the two, each expressed from its own first pose."""
    g0, e0 = truth[0].inverse(), estimate[0].inverse()
    return np.array([np.linalg.norm(((g0 @ g).translation - (e0 @ e).translation)[:2])
                     for g, e in zip(truth, estimate)])


def row(name: str, frames: int, distance: float, err: np.ndarray, ms: str) -> str:
    return (f"| {name} | {frames} | {distance:.1f} | {100 * err[-1] / distance:.2f} | {err.mean():.2f} | "
            f"{err.std():.2f} | {err[-1]:.2f} | {err.max():.2f} | {ms} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recording", type=Path, default=ROOT / "runs/demo/figure8.mcap")
    ap.add_argument("--launch", type=Path, default=ROOT / "launch/record_figure8.yaml",
                    help="the camera rate is this launch file's camera_hz arg")
    ap.add_argument("--camera-hz", type=float, help="instead of the launch file's")
    ap.add_argument("--frames", type=int, help="only the first N frames")
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads (1: the one-core figure)")
    ap.add_argument("--cache", type=Path, help="folder to keep rendered pairs in, and to read them from")
    ap.add_argument("--plot", type=Path, help="write a top view of the trajectories here (PNG)")
    a = ap.parse_args()

    import cv2

    from sojourn.plugins.mars_world import DEFAULT_WORLD, build_meshes, load_world, raycasting_scene
    from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer

    cv2.setNumThreads(a.threads)
    hz = a.camera_hz or float(yaml.safe_load(a.launch.read_text())["args"]["camera_hz"])
    gt_stamps, gt = trajectory(a.recording, "rover/ground_truth")
    wo_stamps, wo = trajectory(a.recording, "rover/odom")
    start, end = max(gt_stamps[0], wo_stamps[0]), min(gt_stamps[-1], wo_stamps[-1])
    stamps = np.arange(start, end + 1, int(round(1e9 / hz)), dtype=np.int64)[:a.frames]

    renderer = StereoRenderer(raycasting_scene(build_meshes(load_world(DEFAULT_WORLD))), StereoCamera.Params())
    infos = renderer.camera_infos(0)
    rig = StereoRig.from_infos(infos["left"], infos["right"])
    base_from_cam = renderer.base_from_optical["left"]
    vo = StereoOdometry(rig, VoConfig())

    truth, visual, wheel, vo_ms, render_s = [], [], [], [], 0.0
    rejected = keyframes = 0
    if a.cache:
        a.cache.mkdir(parents=True, exist_ok=True)
    for n, stamp in enumerate(stamps):
        pose = at(gt_stamps, gt, int(stamp))
        cached = a.cache / f"{n:05d}.npz" if a.cache else None
        t0 = time.perf_counter()
        if cached is not None and cached.exists():
            pair = dict(np.load(cached))
        else:
            pair = renderer.render(pose)
            if cached is not None:
                np.savez(cached, **pair)
        t1 = time.perf_counter()
        result = vo.process_frame(pair["left"], pair["right"], stamp * 1e-9)
        vo_ms.append(1000 * (time.perf_counter() - t1))
        render_s += t1 - t0
        rejected += not result.accepted
        keyframes += result.keyframe
        truth.append(pose)
        visual.append(base_from_cam @ RigidTransform.from_matrix(result.pose) @ base_from_cam.inverse())
        wheel.append(at(wo_stamps, wo, int(stamp)))
        if n % 50 == 0:
            print(f"  frame {n}/{len(stamps)}: {result.inliers} inliers, {result.reason or 'ok'}", file=sys.stderr)

    # Distance driven: along the 50 Hz ground truth over the benchmarked span.
    span = (gt_stamps >= stamps[0]) & (gt_stamps <= stamps[-1])
    xy = np.array([p.translation[:2] for p, keep in zip(gt, span) if keep])
    distance = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    vo_err, wo_err = errors(truth, visual), errors(truth, wheel)
    ms = np.array(vo_ms[1:])  # the first frame only starts the odometry
    print(f"\n{a.recording.name}: {len(stamps)} stereo pairs at {hz:g} Hz over {(stamps[-1] - stamps[0]) * 1e-9:.0f} s "
          f"of sim time; {keyframes} keyframes, {rejected} frames rejected; rendering took {render_s:.0f} s\n")
    print("| odometry | frames | distance m | drift % | mean error m | σ m | final m | max m | ms/frame |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(row("visual (stereo)", len(stamps), distance, vo_err,
              f"{ms.mean():.1f} (median {np.median(ms):.1f}, p95 {np.percentile(ms, 95):.1f})"))
    print(row("wheel (same recording)", len(stamps), distance, wo_err, "–"))
    print(f"\nmean error ratio visual / wheel: {vo_err.mean() / wo_err.mean():.2f}; "
          f"thesis VO: mean 1.79 m, σ 1.16 m; sustained rate on {a.threads} OpenCV thread(s): "
          f"{1000 / ms.mean():.0f} Hz mean, {1000 / np.percentile(ms, 95):.0f} Hz at p95")

    if a.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 5))
        for poses, label, style in ((truth, "ground truth", "k-"), (visual, "visual odometry", "C0-"),
                                    (wheel, "wheel odometry", "C3--")):
            p0 = poses[0].inverse()
            xy = np.array([(p0 @ p).translation[:2] for p in poses])
            ax.plot(xy[:, 0], xy[:, 1], style, label=label, lw=1.2)
        ax.set_aspect("equal")
        ax.set_xlabel("x from start, m")
        ax.set_ylabel("y from start, m")
        ax.set_title(f"figure-eight, {distance:.0f} m: visual mean error {vo_err.mean():.2f} m, "
                     f"wheel {wo_err.mean():.2f} m")
        ax.legend()
        fig.tight_layout()
        a.plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(a.plot, dpi=110)
        print(f"wrote {a.plot}")


if __name__ == "__main__":
    main()
