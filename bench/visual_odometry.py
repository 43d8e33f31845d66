"""Stereo visual odometry on the figure-eight: drift, position error against ground truth, and ms
per frame, next to the wheel odometry of the same recording.

    .venv/bin/python bench/visual_odometry.py                       # runs/demo/figure8.mcap, ~3 min
    .venv/bin/python bench/visual_odometry.py --plot docs/images/visual_odometry_figure8.png
    .venv/bin/python bench/visual_odometry.py --frames 100          # the first 50 s only
    .venv/bin/python bench/visual_odometry.py --cache /tmp/vo_pairs # keep the renders for a re-run
    .venv/bin/python bench/visual_odometry.py --recorded-images --recording runs/figure8/fast_lockstep.mcap
    .venv/bin/python bench/visual_odometry.py --compare runs/demo/visual_odometry.mcap   # the plugin's output

The recording's stereo images are too sparse (its sensors could not keep up with the unpaced
physics: 0.1 Hz), so the pairs are rendered here, offline, with the stereo camera's own renderer
(default params: 424×400, noise σ 1) at the ground-truth pose (``rover/ground_truth``, interpolated)
every 1/camera_hz seconds of sim time, camera_hz being launch/record_figure8.yaml's. Both estimates
and the ground truth are expressed from their own start pose (no fitting); the error is the
distance in the x–y plane. Drift is the final error over the distance driven. ms/frame times
``StereoOdometry.process_frame`` alone (rendering apart), wall and CPU time of its thread, with
OpenCV on one thread: the rate it sustains live on one core is 1000 / that.

``--recorded-images`` takes the recording's own pairs instead (a recording made in lockstep has
them at the camera rate); ``--compare`` scores a recording of launch/replay_visual_odometry.yaml:
the plugin's ``rover/stereo/odom`` against the ground truth, at its stamps.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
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


def camera_stamps(start: int, end: int, hz: float, frames: int | None = None) -> np.ndarray:
    """Every 1/hz s of sim time from ``start`` to ``end`` (ns), the first ``frames`` of them."""
    return np.arange(start, end + 1, int(round(1e9 / hz)), dtype=np.int64)[:frames]


class BaseOdometry:
    """``StereoOdometry`` on the stereo camera's rig and mount (a renderer's, as the plugin learns
    them from its CameraInfos and TF), each frame's pose given as the rover's base pose."""

    def __init__(self, renderer, config: VoConfig | None = None):
        infos = renderer.camera_infos(0)
        self.vo = StereoOdometry(StereoRig.from_infos(infos["left"], infos["right"]), config or VoConfig())
        self.base_from_cam = renderer.base_from_optical["left"]

    def process(self, left: np.ndarray, right: np.ndarray, stamp_ns: int):
        """(base pose, the frame's ``FrameResult``)."""
        result = self.vo.process_frame(left, right, stamp_ns * 1e-9)
        return self.base_from_cam @ RigidTransform.from_matrix(result.pose) @ self.base_from_cam.inverse(), result


def recorded_pairs(path: Path, limit: int | None) -> tuple[np.ndarray, list[dict[str, np.ndarray]]]:
    """The recording's left/right mono8 pairs with one stamp, in stamp order."""
    halves: dict[int, dict[str, np.ndarray]] = {}
    for key, _, _, msg in read_messages(path, ["rover/left/image_raw", "rover/right/image_raw"]):
        halves.setdefault(msg.header.stamp, {})["left" if "/left/" in key else "right"] = msg.data
    stamps = sorted(s for s, h in halves.items() if len(h) == 2)[:limit]
    if len(stamps) < 2:
        raise SystemExit(f"{path} has fewer than two stereo pairs")
    return np.array(stamps, dtype=np.int64), [halves[s] for s in stamps]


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
    ap.add_argument("--recorded-images", action="store_true", help="the recording's pairs, not renders")
    ap.add_argument("--compare", type=Path, metavar="MCAP", help="score the visual odometry recorded in this file "
                    "(launch/replay_visual_odometry.yaml's output) instead of running it")
    a = ap.parse_args()
    if a.compare:
        return compare(a.compare, a.plot)

    import cv2

    from sojourn.plugins.mars_world import DEFAULT_WORLD, build_meshes, load_world, raycasting_scene
    from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer

    cv2.setNumThreads(a.threads)
    hz = a.camera_hz or float(yaml.safe_load(a.launch.read_text())["args"]["camera_hz"])
    gt_stamps, gt = trajectory(a.recording, "rover/ground_truth")
    wo_stamps, wo = trajectory(a.recording, "rover/odom")
    start, end = max(gt_stamps[0], wo_stamps[0]), min(gt_stamps[-1], wo_stamps[-1])
    stamps = camera_stamps(start, end, hz, a.frames)
    recorded = None
    if a.recorded_images:
        stamps, recorded = recorded_pairs(a.recording, a.frames)
        hz = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)

    renderer = StereoRenderer(raycasting_scene(build_meshes(load_world(DEFAULT_WORLD))), StereoCamera.Params())
    vo = BaseOdometry(renderer)

    truth, visual, wheel, vo_ms, vo_cpu_ms, render_s = [], [], [], [], [], 0.0
    rejected = keyframes = 0
    if a.cache:
        a.cache.mkdir(parents=True, exist_ok=True)
    for n, stamp in enumerate(stamps):
        pose = at(gt_stamps, gt, int(stamp))
        cached = a.cache / f"{n:05d}.npz" if a.cache else None
        t0 = time.perf_counter()
        if recorded is not None:
            pair = recorded[n]
        elif cached is not None and cached.exists():
            pair = dict(np.load(cached))
        else:
            pair = renderer.render(pose)
            if cached is not None:
                np.savez(cached, **pair)
        t1, c1 = time.perf_counter(), time.thread_time()
        base, result = vo.process(pair["left"], pair["right"], stamp)
        vo_ms.append(1000 * (time.perf_counter() - t1))
        vo_cpu_ms.append(1000 * (time.thread_time() - c1))
        render_s += t1 - t0
        rejected += not result.accepted
        keyframes += result.keyframe
        truth.append(pose)
        visual.append(base)
        wheel.append(at(wo_stamps, wo, int(stamp)))
        if n % 50 == 0:
            print(f"  frame {n}/{len(stamps)}: {result.inliers} inliers, {result.reason or 'ok'}", file=sys.stderr)

    distance = driven(gt_stamps, gt, stamps)
    ms, cpu = np.array(vo_ms[1:]), np.array(vo_cpu_ms[1:])  # the first frame only starts the odometry
    source = "recorded" if recorded is not None else "rendered"
    print(f"\n{a.recording.name}: {len(stamps)} {source} stereo pairs at {hz:g} Hz over "
          f"{(stamps[-1] - stamps[0]) * 1e-9:.0f} s of sim time; {keyframes} keyframes, {rejected} frames rejected; "
          f"rendering took {render_s:.0f} s\n")
    vo_err, wo_err = table(distance, truth, visual, wheel,
                           f"{ms.mean():.1f} wall (median {np.median(ms):.1f}, p95 {np.percentile(ms, 95):.1f}); "
                           f"{cpu.mean():.1f} CPU (p95 {np.percentile(cpu, 95):.1f})")
    print(f"sustained rate on {a.threads} OpenCV thread(s): {1000 / ms.mean():.0f} Hz at the mean wall time, "
          f"{1000 / np.percentile(ms, 95):.0f} Hz at its p95, {1000 / cpu.mean():.0f} Hz at the mean CPU time; "
          f"load average {os.getloadavg()[0]:.1f}")
    if a.plot:
        plot(a.plot, distance, truth, visual, wheel, vo_err, wo_err)


def driven(gt_stamps: np.ndarray, gt: list[RigidTransform], stamps: np.ndarray) -> float:
    """Distance driven in the plane, along the 50 Hz ground truth over the span of ``stamps``."""
    span = (gt_stamps >= stamps[0]) & (gt_stamps <= stamps[-1])
    xy = np.array([p.translation[:2] for p, keep in zip(gt, span) if keep])
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())


def table(distance, truth, visual, wheel, ms: str) -> tuple[np.ndarray, np.ndarray]:
    vo_err, wo_err = errors(truth, visual), errors(truth, wheel)
    print("| odometry | frames | distance m | drift % | mean error m | σ m | final m | max m | ms/frame |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(row("visual (stereo)", len(truth), distance, vo_err, ms))
    print(row("wheel (same recording)", len(truth), distance, wo_err, "–"))
    print(f"\nmean error ratio visual / wheel: {vo_err.mean() / wo_err.mean():.2f} "
          f"(thesis VO: mean 1.79 m, σ 1.16 m; thesis wheel odometer: mean 4.04 m)")
    return vo_err, wo_err


def compare(path: Path, plot_to: Path | None) -> None:
    """Score a recording that holds the plugin's output, the wheel odometry and the ground truth."""
    vo_stamps, vo = trajectory(path, "rover/stereo/odom")
    gt_stamps, gt = trajectory(path, "rover/ground_truth")
    wo_stamps, wo = trajectory(path, "rover/odom")
    keep = (vo_stamps >= max(gt_stamps[0], wo_stamps[0])) & (vo_stamps <= min(gt_stamps[-1], wo_stamps[-1]))
    stamps, visual = vo_stamps[keep], [p for p, k in zip(vo, keep) if k]
    truth = [at(gt_stamps, gt, int(s)) for s in stamps]
    wheel = [at(wo_stamps, wo, int(s)) for s in stamps]
    distance = driven(gt_stamps, gt, stamps)
    print(f"\n{path.name}: {len(stamps)} visual odometry poses over {(stamps[-1] - stamps[0]) * 1e-9:.0f} s of sim time\n")
    vo_err, wo_err = table(distance, truth, visual, wheel, "(the plugin's log)")
    if plot_to:
        plot(plot_to, distance, truth, visual, wheel, vo_err, wo_err)


def plot(path: Path, distance, truth, visual, wheel, vo_err, wo_err) -> None:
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
    ax.set_title(f"figure-eight, {distance:.0f} m: mean error visual {vo_err.mean():.2f} m, wheel {wo_err.mean():.2f} m")
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
