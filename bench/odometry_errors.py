"""How does each odometry in a recording err in heading, step by step, against the ground truth?

    .venv/bin/python bench/odometry_errors.py runs/seeds/seed_0/mission.mcap
    .venv/bin/python bench/odometry_errors.py RECORDING.mcap --odom rover/odom --step 0.5

Per odometry, over steps of ``--step`` seconds: the heading change's error against the truth's
(rms and mean: scatter, and a bias that adds up one way), the σ of the heading change that the
odometry itself reports (the growth of its pose covariance's yaw variance over the step: is it
calibrated?), the heading error summed over the drive, and a least-squares fit of the step's error
to the step's turn (error ≈ k·turn + c): k is how far the odometry over-turns, as a fraction (a
wheel odometry's effective track width off), and the rms left after the fit. Whether a SLAM may put
an odometry's step beside each scan match's (`pose_graph.odometry_beside_matches`) depends on
these: docs/results.md.
"""

from __future__ import annotations

import argparse
import math
import sys

import sojourn.core  # noqa: F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

from sojourn.core.recording import read_messages
from sojourn.plugins.evaluator.metrics import _wrap as wrap
from sojourn.plugins.slam.sources import planar_pose


def samples(path: str, keys: list[str]) -> dict[str, np.ndarray]:
    """Per key: rows of (stamp ns, x, y, θ, reported yaw variance)."""
    rows: dict[str, list] = {k: [] for k in keys}
    for key, _, _, msg in read_messages(path, topics=keys):
        cov = np.asarray(getattr(msg.pose, "covariance", ()), dtype=float)
        yaw_var = float(cov.reshape(6, 6)[5, 5]) if cov.size == 36 else math.nan
        rows[key].append((msg.header.stamp, *planar_pose(msg), yaw_var))
    return {k: np.array(v).reshape(-1, 5) for k, v in rows.items()}


def heading_errors(odom: np.ndarray, truth: np.ndarray, step_s: float) -> dict:
    """The figures of the module docstring for one odometry against the truth."""
    t = odom[:, 0]
    picks = [0]
    for i in range(1, len(t)):
        if t[i] - t[picks[-1]] >= step_s * 1e9:
            picks.append(i)
    o = odom[picks]
    o = o[(o[:, 0] >= truth[0, 0]) & (o[:, 0] <= truth[-1, 0])]
    # The truth's heading at the odometry's stamps (unwrapped, so interpolation never jumps a turn).
    truth_heading = np.interp(o[:, 0], truth[:, 0], np.unwrap(truth[:, 3]))
    turn_true = np.diff(truth_heading)
    turn_odom = wrap(np.diff(o[:, 3]))
    err = wrap(turn_odom - turn_true)
    reported = np.sqrt(np.clip(np.diff(o[:, 4]), 0, None))
    fit = np.column_stack([turn_true, np.ones_like(turn_true)])
    (k, c), *_ = np.linalg.lstsq(fit, err, rcond=None)
    left = err - fit @ np.array([k, c])
    return {"steps": len(err), "rms": np.degrees(np.sqrt(np.mean(err ** 2))), "mean": np.degrees(err.mean()),
            "reported": np.degrees(np.nanmedian(reported)) if np.isfinite(reported).any() else math.nan,
            "drift": np.degrees(err.sum()), "over_turn": k, "left": np.degrees(np.sqrt(np.mean(left ** 2)))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording")
    ap.add_argument("--odom", action="append", metavar="KEY", help="an Odometry topic (repeatable; default: "
                    "rover/odom and rover/stereo/odom)")
    ap.add_argument("--truth", default="rover/ground_truth", metavar="KEY")
    ap.add_argument("--step", type=float, default=1.0, metavar="S", help="seconds per step")
    a = ap.parse_args()
    keys = a.odom or ["rover/odom", "rover/stereo/odom"]
    data = samples(a.recording, [a.truth, *keys])
    if len(data[a.truth]) < 2:
        print(f"{a.recording}: no ground truth on {a.truth}", file=sys.stderr)
        return 1
    print(f"{a.recording}: heading change per {a.step:g} s against {a.truth}")
    print(f"{'odometry':22s} {'steps':>6s} {'rms °':>8s} {'mean °':>8s} {'reported σ °':>13s} {'summed °':>9s} "
          f"{'over-turn':>10s} {'rms left °':>11s}")
    for key in keys:
        if len(data[key]) < 2:
            print(f"{key:22s} no samples")
            continue
        r = heading_errors(data[key], data[a.truth], a.step)
        print(f"{key:22s} {r['steps']:6d} {r['rms']:8.3f} {r['mean']:+8.4f} {r['reported']:13.3f} {r['drift']:+9.2f} "
              f"{100 * r['over_turn']:+9.1f}% {r['left']:11.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
