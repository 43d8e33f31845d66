"""The top-view plot of a recorded drive, and its drift figures."""

from __future__ import annotations

import numpy as np

from sojourn.core.recording import McapRecorder
from sojourn.plugins.mars_world.plot import plot_run
from sojourn.schemas import Header, Odometry, Pose, Quaternion, Vector3
from sojourn.schemas.nav import PoseWithCovariance


def odom(frame: str, stamp: int, x: float, y: float) -> Odometry:
    return Odometry(header=Header(stamp=stamp, frame_id=frame), child_frame_id="base_link",
                    pose=PoseWithCovariance(pose=Pose(position=Vector3(x=x, y=y), orientation=Quaternion())))


def test_plot_run_writes_a_png_with_the_drift(tmp_path):
    rec = tmp_path / "run.mcap"
    with McapRecorder(rec) as r:
        for i in range(50):
            t = (i + 1) * 10**8
            r.write("rover/ground_truth", odom("world", t, 0.1 * i, 0.0), t)
            r.write("rover/odom", odom("odom", t, 0.1 * i, 0.002 * i), t)  # drifts sideways
    out = tmp_path / "run.png"
    figures = plot_run(rec, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert np.isclose(figures["distance_m"], 4.9)
    assert np.isclose(figures["final_error_m"], 0.098)
    assert np.isclose(figures["mean_error_m"], np.mean(0.002 * np.arange(50)))
