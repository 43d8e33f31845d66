"""The stereo visual odometry's error under different light: the same drive rendered again per
setting — the sun's height, shadows, the rover's own shadow, sand, the exposure — and scored
against the ground truth.

    .venv/bin/python bench/vo_light.py runs/seeds/seed_0/mission.mcap [--frames 600] [--jobs 2] \\
        [--images docs/images/camera_light] [--only NAME ...]

A recording's ground truth (``rover/ground_truth``) is sampled every 1/camera_hz s of sim time
(2 Hz, the mission's), the stereo pair rendered there by the stereo camera's renderer with a
setting's world light, surface and camera params (the same world otherwise: the recording's
meshes are rebuilt from ``--world``), and run through ``StereoOdometry`` (OpenCV on one thread).
Scored as the thesis does: mean and σ of the x–y error from the first pose, no fitting; the
distance scale is the median chord ratio over 5 s (bench/vo_scale.py); its spread along the drive is
the per-segment scale: the drive cut every ``--segment-m`` metres of true travel, each piece's length
along 5-s chords, estimate over truth (σ, least and most over the pieces; on a chained navigation
drive these are what add up between the goals). One row per setting.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from visual_odometry import BaseOdometry, at, camera_stamps, driven, errors, trajectory  # noqa: E402
from vo_scale import distance_scale  # noqa: E402

#: name → (world light, world surface, camera params) overrides. The first is the look before the
#: world had a sun that moves: a fixed sun 40° up in the north-west, no shadows, no sand, a fixed gain.
SETTINGS: dict[str, tuple[dict, dict, dict]] = {
    "plain: 40° fixed sun, no shadows, no sand, fixed gain": (
        {"fixed": True, "sky_share": 0.3}, {"sand_fraction": 0.0},
        {"sun_azimuth_deg": 315, "sun_elevation_deg": 40, "shadows": False, "rover_shadow_box": None,
         "exposure": {"auto": False, "full_well_e": None}}),
    "Mars default: 16:00 (28°, sinking), shadows, 25 % sand at half contrast, auto-exposure, shot noise": ({}, {}, {}),
    "noon sun (72°)": ({"local_time_h": 12.0}, {}, {}),
    "low sun, 17:00 (14°)": ({"local_time_h": 17.0}, {}, {}),
    "no sand": ({}, {"sand_fraction": 0.0}, {}),
    "half the ground sand": ({}, {"sand_fraction": 0.5}, {}),
    "sand at 30 % of the soil's contrast": ({}, {"sand_contrast": 0.3}, {}),
    "sand at 15 % of the soil's contrast": ({}, {"sand_contrast": 0.15}, {}),
    "no rover shadow": ({}, {}, {"rover_shadow_box": None}),
    "dusty sky (60 % of the light diffuse)": ({"sky_share": 0.6}, {}, {}),
}


def segment_scales(est: np.ndarray, truth: np.ndarray, segment_m: float, span: int = 10) -> np.ndarray:
    """Estimate over truth of the length along ``span``-sample chords (N×2 each), per piece of
    ``segment_m`` metres of true travel (a last piece shorter than half of that is left out)."""
    step = lambda a: np.hypot(*(a[span:] - a[:-span]).T)  # noqa: E731
    e, t = step(est), step(truth)
    travelled = np.cumsum(t) / span                      # each chord counts span times: per-sample length
    piece = (travelled // segment_m).astype(int)
    out = [e[piece == k].sum() / t[piece == k].sum() for k in range(piece.max() + 1)
           if t[piece == k].sum() / span > segment_m / 2]
    return np.array(out)


def run(name: str, recording: Path, world_file: str, frames: int | None, hz: float, images: Path | None,
        segment_m: float = 20.0) -> dict:
    import cv2

    from sojourn.plugins.mars_world import build_meshes, load_world, raycasting_scene
    from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer

    cv2.setNumThreads(1)
    light, surface, camera = SETTINGS[name]
    world = load_world(world_file)
    world = world.model_copy(update={"light": world.light.model_copy(update=light),
                                     "surface": world.surface.model_copy(update=surface)})
    params = StereoCamera.Params.model_validate({"world": world_file, **camera})
    renderer = StereoRenderer(raycasting_scene(build_meshes(world)), params, world)
    vo = BaseOdometry(renderer)
    gs, gt = trajectory(recording, "rover/ground_truth")
    stamps = camera_stamps(gs[0], gs[-1], hz, frames)
    truth, est, rejected = [], [], 0
    for n, stamp in enumerate(stamps):
        pose = at(gs, gt, int(stamp))
        pair = renderer.render(pose, int(stamp))
        if images is not None and n == len(stamps) // 3:
            images.mkdir(parents=True, exist_ok=True)
            slug = name.split(":")[0].split(" (")[0].replace(" ", "_").replace(",", "").replace("%", "pct")
            cv2.imwrite(str(images / f"{slug}.png"), pair["left"])
        base, result = vo.process(pair["left"], pair["right"], stamp)
        rejected += not result.accepted
        truth.append(pose)
        est.append(base)
    err = errors(truth, est)
    xy, truth_xy = np.array([p.translation[:2] for p in est]), np.array([p.translation[:2] for p in truth])
    scale, pieces = distance_scale(xy, truth_xy), segment_scales(xy, truth_xy, segment_m)
    return {"name": name, "frames": len(stamps), "distance": driven(gs, gt, stamps), "mean": float(err.mean()),
            "std": float(err.std()), "final": float(err[-1]), "rejected": rejected, "scale": scale,
            "pieces": pieces}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("--world", default=str(ROOT / "plugins/mars_world/worlds/rock_field.yaml"))
    ap.add_argument("--frames", type=int, help="only the first N pairs")
    ap.add_argument("--camera-hz", type=float, default=2.0)
    ap.add_argument("--jobs", type=int, default=1, help="settings rendered at once")
    ap.add_argument("--images", type=Path, help="write one left image per setting here")
    ap.add_argument("--only", nargs="+", help="settings whose name starts with one of these")
    ap.add_argument("--segment-m", type=float, default=20.0, help="length of the pieces the scale's spread is read on")
    a = ap.parse_args()
    names = [n for n in SETTINGS if not a.only or any(n.startswith(o) for o in a.only)]
    def line(r: dict) -> str:
        p = 100 * (r["pieces"] - 1)
        spread = f"{p.std():.2f} | {p.min():+.2f} / {p.max():+.2f}" if len(p) else "– | – (shorter than a piece)"
        return (f"| {r['name']} | {r['mean']:.3f} | {r['std']:.3f} | {r['final']:.3f} | {r['scale']:.4f} | "
                f"{spread} | {r['rejected']} |")

    rows = []
    with ProcessPoolExecutor(a.jobs) as pool:
        for r in pool.map(run, names, *zip(*[(a.recording, a.world, a.frames, a.camera_hz, a.images, a.segment_m)] * len(names))):
            rows.append(r)
            print(line(r), file=sys.stderr, flush=True)     # as each ends: a long run shows its progress
    print(f"\n{a.recording}: {rows[0]['frames']} pairs at {a.camera_hz:g} Hz, {rows[0]['distance']:.1f} m driven\n")
    print(f"| light | mean ‖P_err‖ [m] | σ [m] | final [m] | distance scale | per {a.segment_m:g} m: σ [%] | "
          "least / most [%] | frames rejected |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(line(r))


if __name__ == "__main__":
    main()
