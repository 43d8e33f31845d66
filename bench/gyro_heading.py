"""The gyro's heading replayed from a recording's IMU against the ground truth's yaw: where does the
odometry's heading go wrong? Every `rover/imu` sample through `GyroHeading` (the code as it is now,
bias learning off: the recording says nothing of when the wheels stood), beside the recorded
odometry's heading, both minus the truth's, every `--every` s of sim time.

    .venv/bin/python bench/gyro_heading.py runs/bench_nav/sparse.mcap [-n rover] [--every 40]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def turned(samples: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The yaw of (stamp, yaw) samples at the stamps ``t``, unwrapped, less its value at t[0]."""
    yaw = np.unwrap(samples[:, 1])
    return np.interp(t, samples[:, 0], yaw) - np.interp(t[0], samples[:, 0], yaw)


def main() -> int:
    from sojourn.core.recording import read_messages
    from sojourn.plugins.wheel_odometry.gyro import GyroConfig, GyroHeading

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("-n", "--namespace", default="rover")
    ap.add_argument("--every", type=float, default=40.0, help="s of sim time between rows")
    a = ap.parse_args()
    ns = a.namespace
    imu, truth, odom = [], [], []
    for key, _, _, m in read_messages(a.recording, topics=[f"{ns}/imu", f"{ns}/ground_truth", f"{ns}/odom"]):
        if key.endswith("/imu"):
            w, f = m.angular_velocity, m.linear_acceleration
            imu.append((m.header.stamp, w.x, w.y, w.z, f.x, f.y, f.z))
        else:
            (truth if key.endswith("/ground_truth") else odom).append((m.header.stamp, m.pose.pose.orientation.yaw()))
    if not imu or not truth:
        print(f"{a.recording}: needs {ns}/imu and {ns}/ground_truth", file=sys.stderr)
        return 2
    imu, truth = np.array(imu), np.array(truth)
    gyro = GyroHeading(GyroConfig(bias_sigma=0))
    heading = np.empty(len(imu))
    for k, r in enumerate(imu):
        gyro.add(int(r[0]), r[1:4], r[4:7])
        heading[k] = gyro.heading
    t = imu[:, 0]
    true_turn = turned(truth, t)
    recorded = turned(np.array(odom), t) if odom else None
    print(f"{'sim s':>7} {'truth turned [°]':>17} {'gyro − truth [°]':>17} {'recorded odom − truth [°]':>26}")
    step = max(1, int(np.searchsorted(t, t[0] + a.every * 1e9)))
    for k in list(range(0, len(t), step)) + [len(t) - 1]:
        odom_err = f"{math.degrees(recorded[k] - true_turn[k]):26.2f}" if recorded is not None else f"{'–':>26}"
        print(f"{(t[k] - t[0]) / 1e9:7.1f} {math.degrees(true_turn[k]):17.1f} "
              f"{math.degrees(heading[k] - true_turn[k]):17.2f} {odom_err}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
