"""A recorded simulator run replays: its joint states, replayed with the recorded clock into
another namespace, drive the wheel odometry there to where the rover really went."""

from __future__ import annotations

import time

import numpy as np

from conftest import Collector, joined, run_file, sojourn, start, stop_launcher, wait_for
from sojourn.core import bus, codec
from sojourn.core.recording import read_messages
from sojourn.plugins.sojourner import DriveCommand
from sojourn.schemas import Odometry


def test_recorded_drive_replays_into_the_odometry(tmp_path, namespace, port):
    rec = tmp_path / "drive.mcap"
    f = run_file(tmp_path, namespace, port, f"""
        clock: sim
        plugins:
          - {{name: sim, plugin: sim, clock: wall, params: {{real_time_factor: 1.0}}}}
          - {{name: recorder, plugin: recorder, params: {{output: "{rec}"}}}}
        """)
    proc = start("launch", str(f))
    try:
        session = joined(port, namespace, "sim", "recorder")
        drive = session.declare_publisher(f"{namespace}/drive")
        forward = DriveCommand(wheel_velocity=np.full(6, 2.0), steering_angle=np.zeros(4))  # 0.13 m/s
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            drive.put(codec.encode(forward))
            time.sleep(0.05)
        session.close()
    finally:
        out = stop_launcher(proc)
    assert proc.returncode == 0, out
    truth = [m for k, _, _, m in read_messages(rec) if k.endswith("/ground_truth")]
    assert truth and truth[-1].pose.pose.position.x > 0.2, "the rover drove forward"

    other = f"{namespace}r"
    port2 = bus.free_port()
    g = run_file(tmp_path, other, port2, """
        clock: sim
        plugins:
          - {name: tf, plugin: tf}
          - {name: odometry, plugin: wheel_odometry}
        """)
    proc2 = start("launch", str(g))
    try:
        session = joined(port2, other, "tf", "odometry")
        odom = Collector(session, f"{other}/odom", Odometry)
        replay = sojourn("replay", str(rec), "--fast", "--remap-namespace", f"{namespace}={other}",
                         "--topics", f"{namespace}/joint_states", f"{namespace}/clock",
                         "--connect", f"tcp/127.0.0.1:{port2}", timeout=60)
        assert replay.returncode == 0, replay.stdout
        wait_for(lambda: len(odom) > 50, timeout=10, what="odometry from the replayed joint states")
        time.sleep(0.5)
        last = odom.items[-1]
        # Flat ground, exact encoders: the dead reckoning ends where the ground truth did.
        assert abs(last.pose.pose.position.x - truth[-1].pose.pose.position.x) < 0.03
        assert abs(last.pose.pose.position.y) < 0.01
        session.close()
    finally:
        out2 = stop_launcher(proc2)
    assert proc2.returncode == 0, out2
