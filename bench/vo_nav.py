"""The visual odometry's settings scored where the navigation uses it: as the distance of the
SLAM's prior (odometry_fusion: the gyro odometry's heading, the visual odometry's distance), at
the goals of a recorded navigation drive, over several draws of the camera's pixel noise.

    .venv/bin/python bench/vo_nav.py runs/bench_nav/moderate.mcap [--seeds 0 1 2] [--cache runs/vo_nav] \\
        [--setting 'name={"keyframes": {"min_tracked": 120}}' ...]

The drive's ground truth (``rover/ground_truth``) is sampled every 1/camera_hz s and the stereo pair
rendered there by the stereo camera's renderer (the world from the recording's ``--world``; a seed
per draw of the pixel noise; ``--cache`` keeps them), each setting's ``StereoOdometry`` run on the
pairs (OpenCV on one thread), its motion fused with the recorded gyro odometry (``rover/odom``) by
``HeadingDistanceFusion`` as the live node does, and read at each goal's end (``NavRun``'s goals)
against the truth: what the SLAM's prior alone would have been there. Also per setting: the
distance scale (median 5-s chord ratio, bench/vo_scale.py), the per-20 m scale's σ
(bench/vo_light.py), the share of pairs that became keyframes and the CPU ms per pair.
A live drive's images differ from these renders in their last bits (another draw of the same noise).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import sojourn.core  # noqa: E402,F401  (the pinned SIMD kernels before numpy: core/simd.py)
import numpy as np  # noqa: E402

from visual_odometry import BaseOdometry, at, camera_stamps, trajectory  # noqa: E402
from vo_light import segment_scales  # noqa: E402
from vo_scale import distance_scale  # noqa: E402

def navigation_setting() -> dict:
    """The visual odometry's settings in launch/navigate.yaml, as the launcher reads them (not a copy)."""
    from sojourn.core.launch import load_launch

    return next(p for p in load_launch(ROOT / "launch" / "navigate.yaml").spec.plugins
                if p.plugin == "visual_odometry").params["vo"]


class Drive:
    """What every setting is scored against, read from the recording once: the ground truth, the
    gyro odometry's history and the goals' ends with the truth there."""

    def __init__(self, recording: Path):
        from sojourn.core.recording import read_messages
        from sojourn.plugins.navigator.report import NavRun
        from sojourn.plugins.odometry_fusion import HeadingHistory, planar, tilt

        self.recording = recording
        self.gs, self.gt = trajectory(recording, "rover/ground_truth")
        self.history = HeadingHistory(keep_ns=1 << 62)
        for _, _, _, msg in read_messages(recording, ["rover/odom"]):
            self.history.add(planar(msg), tilt(msg))
        run = NavRun.read(recording)
        self.ends = np.array([g.end_ns for g in run.goals()])
        self.truth_at_ends = run.truth.at(self.ends).positions[:, :2]


def pairs(drive: Drive, world_file: str, seed: int, hz: float, cache: Path | None) -> dict[str, np.ndarray]:
    """The drive's stereo pairs rendered with pixel-noise ``seed`` (stamps, left, right)."""
    path = cache / f"{drive.recording.stem}-seed{seed}.npz" if cache else None
    if path is not None and path.exists():
        return dict(np.load(path))
    from sojourn.plugins.mars_world import build_meshes, load_world, raycasting_scene
    from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer

    world = load_world(world_file)
    renderer = StereoRenderer(raycasting_scene(build_meshes(world)),
                              StereoCamera.Params.model_validate({"world": world_file, "seed": seed}), world)
    stamps = camera_stamps(drive.gs[0], drive.gs[-1], hz)
    images = [renderer.render(at(drive.gs, drive.gt, int(s)), int(s)) for s in stamps]
    out = {"stamps": stamps, "left": np.array([i["left"] for i in images]), "right": np.array([i["right"] for i in images])}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **out)
    return out


def prior_at_goals(drive: Drive, stamps: np.ndarray, poses: list) -> np.ndarray:
    """The gyro odometry's heading with this track's distance (its base poses, RigidTransform),
    fused as odometry_fusion does — each step's body-frame motion, levelled by the gyro odometry's
    tilt — against the truth at each goal's end (m)."""
    from sojourn.core.transforms import yaw_from_quat
    from sojourn.plugins.odometry_fusion import HeadingDistanceFusion

    fusion = HeadingDistanceFusion(drive.history, max_gap_ns=int(2e9))
    fused = []
    for i, (s, p) in enumerate(zip(stamps, poses)):
        if drive.history.covers(int(s)):
            motion = (int(stamps[i - 1]), (poses[i - 1].inverse() @ p).translation) if i else None
            x, y, _ = p.translation
            fused.append(fusion.step((int(s), x, y, yaw_from_quat(p.rotation)), True, motion)[:3])
    fused = np.array(fused)
    est = np.column_stack([np.interp(drive.ends, fused[:, 0], fused[:, 1]),
                           np.interp(drive.ends, fused[:, 0], fused[:, 2])])
    return np.hypot(*(est - drive.truth_at_ends).T)


def score(drive: Drive, images: dict[str, np.ndarray], setting: dict) -> dict:
    import cv2

    from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer
    from sojourn.plugins.visual_odometry import VoConfig

    cv2.setNumThreads(1)
    vo = BaseOdometry(StereoRenderer(None, StereoCamera.Params()), VoConfig.model_validate(setting))  # the rig alone
    est, keyframes, cpu = [], 0, time.process_time()
    for stamp, left, right in zip(images["stamps"], images["left"], images["right"]):
        base, result = vo.process(left, right, int(stamp))
        keyframes += result.keyframe
        est.append(base)
    cpu = (time.process_time() - cpu) / len(est)
    xy = np.array([p.translation[:2] for p in est])
    truth = np.array([at(drive.gs, drive.gt, int(s)).translation[:2] for s in images["stamps"]])
    goals = prior_at_goals(drive, images["stamps"], est)
    return {"goals": float(goals.mean()), "scale": distance_scale(xy, truth),
            "piece_sd": float(100 * (segment_scales(xy, truth, 20.0) - 1).std()),
            "keyframes": keyframes / len(est), "ms": 1000 * cpu}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", type=Path, help="a navigation drive (bench/nav.py's, or launch/navigate.yaml's)")
    ap.add_argument("--world", help="its world file (default: plugins/mars_world/worlds/nav_<stem>.yaml)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="pixel-noise seeds, one render each")
    ap.add_argument("--camera-hz", type=float, default=2.0)
    ap.add_argument("--cache", type=Path, help="folder to keep the renders in (0.55 GB a 13-min drive), and read")
    ap.add_argument("--setting", action="append", default=[], metavar='NAME=JSON',
                    help="a VoConfig (config.py) to score, instead of the two defaults")
    a = ap.parse_args()
    world = a.world or str(ROOT / "plugins/mars_world/worlds" / f"nav_{a.recording.stem}.yaml")
    settings = ({k: json.loads(v) for k, v in (s.split("=", 1) for s in a.setting)} if a.setting else
                {"defaults (the figure-eight's)": {}, "navigate.yaml's": navigation_setting()})
    drive = Drive(a.recording)
    rows = {name: [] for name in settings}
    for seed in a.seeds:
        images = pairs(drive, world, seed, a.camera_hz, a.cache)
        for name, setting in settings.items():
            rows[name].append(score(drive, images, setting))
            print(f"seed {seed}: {name}: {rows[name][-1]}", file=sys.stderr, flush=True)
    print(f"\n{a.recording}: {len(images['stamps'])} pairs at {a.camera_hz:g} Hz, pixel-noise seeds {a.seeds}\n")
    print("| visual odometry | prior at the goals, mean [m], per seed | over seeds | distance scale | "
          "per 20 m: σ [%] | keyframes / pairs | CPU ms / pair |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, r in rows.items():
        m = lambda k: statistics.mean(x[k] for x in r)  # noqa: E731
        per_seed = " / ".join("%.3f" % x["goals"] for x in r)
        scales = " / ".join("%.4f" % x["scale"] for x in r)
        print(f"| {name} | {per_seed} | **{m('goals'):.3f}** | {scales} | {m('piece_sd'):.2f} | "
              f"{m('keyframes'):.2f} | {m('ms'):.1f} |")


if __name__ == "__main__":
    main()
