"""The visual odometry's distance scale on a recording's own stereo pairs, per KLT window size.

    .venv/bin/python bench/vo_scale.py runs/seeds/seed_*/mission.mcap [--windows 21/21 11/11 21/11 11/21]

A recording with the stereo images (launch/mission.yaml records them) is run through
``StereoOdometry`` once per setting (tracking window / stereo window, px; OpenCV on one thread)
and scored against its ground truth at the pairs' stamps: scale = the median over every pair of
frames 10 apart (5 s at 2 Hz, ≥ 0.5 m apart) of the estimate's displacement over the truth's (a
chord, so frame-to-frame jitter does not count as distance); mean and final x–y error from the
first pose, no fitting. A scale under 1 is a distance measured short.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from visual_odometry import BaseOdometry, at, recorded_pairs, trajectory  # noqa: E402

from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer  # noqa: E402
from sojourn.plugins.visual_odometry import VoConfig  # noqa: E402

SPAN = 10


def score(path: Path, tracking: int, stereo: int, frames: int | None) -> tuple[float, float, float]:
    stamps, pairs = recorded_pairs(path, frames)
    gs, gt = trajectory(path, "rover/ground_truth")
    cfg = VoConfig.model_validate({"tracking": {"window_px": tracking}, "stereo": {"window_px": stereo}})
    vo = BaseOdometry(StereoRenderer(None, StereoCamera.Params()), cfg)   # the rig alone
    est = np.array([vo.process(pair["left"], pair["right"], stamp)[0].translation[:2]
                    for stamp, pair in zip(stamps, pairs)])
    truth = np.array([at(gs, gt, int(s)).translation[:2] for s in stamps])
    err = np.hypot(*((est - est[0]) - (truth - truth[0])).T)
    return distance_scale(est, truth), float(err.mean()), float(err[-1])


def distance_scale(est: np.ndarray, truth: np.ndarray, span: int = SPAN) -> float:
    """The median over every pair of samples ``span`` apart (≥ 0.5 m apart in truth) of the
    estimate's chord over the truth's (N×2 each): a distance scale that jitter does not lengthen."""
    chord = lambda a: np.hypot(*(a[span:] - a[:-span]).T)  # noqa: E731
    ok = chord(truth) > 0.5
    return float(np.median(chord(est)[ok] / chord(truth)[ok])) if ok.any() else float("nan")


def main() -> None:
    import cv2
    cv2.setNumThreads(1)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recordings", nargs="+", type=Path)
    ap.add_argument("--windows", nargs="+", default=["21/21", "11/11", "11/21", "21/11"],
                    metavar="TRACKING/STEREO", help="KLT window sides, px")
    ap.add_argument("--frames", type=int, help="only the first N pairs")
    a = ap.parse_args()
    print("| recording | tracking / stereo window [px] | scale | mean error [m] | final error [m] |")
    print("|---|---|---:|---:|---:|")
    rows: dict[str, list[float]] = {}
    for path in a.recordings:
        for w in a.windows:
            tracking, stereo = (int(x) for x in w.split("/"))
            s, mean, final = score(path, tracking, stereo, a.frames)
            rows.setdefault(w, []).append(s)
            print(f"| {path.parent.name}/{path.name} | {w} | {s:.4f} | {mean:.3f} | {final:.3f} |", flush=True)
    print("\n| tracking / stereo window [px] | scale, mean over recordings | min–max |\n|---|---:|---|")
    for w, v in rows.items():
        print(f"| {w} | {np.mean(v):.4f} | {min(v):.4f}–{max(v):.4f} |")


if __name__ == "__main__":
    main()
