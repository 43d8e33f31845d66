"""odometry_fusion: the heading of one odometry, the distance of another."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from conftest import Collector, launched, wait_for
from sojourn.core import bus, codec
from sojourn.plugins.odometry_fusion import HeadingDistanceFusion, HeadingHistory
from sojourn.schemas import Header, Odometry, Pose, Quaternion, Vector3
from sojourn.schemas.nav import PoseWithCovariance

S = 1_000_000_000


def truth(seconds: float = 120.0, hz: float = 50.0) -> np.ndarray:
    """(stamp, x, y, yaw) of a drive of arcs and straights at 0.25 m/s."""
    t = np.arange(0, seconds, 1 / hz)
    rate = 0.15 * np.sin(t / 9.0) * (np.sin(t / 23.0) > -0.3)
    yaw = np.cumsum(rate) / hz
    x = np.cumsum(0.25 * np.cos(yaw)) / hz
    y = np.cumsum(0.25 * np.sin(yaw)) / hz
    return np.stack([(t * S).round(), x, y, yaw], axis=1)


def dead_reckoned(track: np.ndarray, scale: float, yaw_drift_per_m: float) -> np.ndarray:
    """The same drive as an odometry whose distance is ``scale`` × and whose heading drifts."""
    step = np.hypot(np.diff(track[:, 1]), np.diff(track[:, 2]))
    yaw = track[:, 3] + yaw_drift_per_m * np.concatenate([[0], np.cumsum(step)])
    heading = (yaw[:-1] + yaw[1:]) / 2
    x = np.concatenate([[0], np.cumsum(scale * step * np.cos(heading))])
    y = np.concatenate([[0], np.cumsum(scale * step * np.sin(heading))])
    return np.stack([track[:, 0], x, y, yaw], axis=1)


def fuse(heading: np.ndarray, translation: np.ndarray, max_gap_s: float = 2.0):
    history = HeadingHistory(int(60 * S))
    fusion = HeadingDistanceFusion(history, int(max_gap_s * S))
    out, j = [], 0
    for row in translation:
        while j < len(heading) and heading[j, 0] <= row[0]:
            history.add((int(heading[j, 0]), *heading[j, 1:]))
            j += 1
        out.append(fusion.step((int(row[0]), *row[1:])))
    return np.array(out), fusion


def test_the_fused_track_takes_the_heading_of_one_and_the_distance_of_the_other():
    gt = truth()
    wheels = dead_reckoned(gt, 1.045, 0.0)              # slip and a radius off: 4.5 % long, gyro heading
    vo = dead_reckoned(gt, 1.0, math.radians(0.5))[::25]   # 2 Hz, true distance, heading drifting 0.5°/m
    fused, fusion = fuse(wheels, vo)
    at = gt[::25]
    error = lambda track: float(np.hypot(track[-1, 1] - at[-1, 1], track[-1, 2] - at[-1, 2]))
    net = float(np.hypot(at[-1, 1], at[-1, 2]))
    assert net > 15
    assert error(wheels[::25]) > 0.04 * net              # the wheels' distance runs long
    assert error(vo) > 0.5                               # the visual odometry's heading bends it
    # Both fixed; what remains is the visual odometry's heading drift within each half second.
    assert error(fused) < 0.02 * error(wheels[::25])
    assert np.allclose(fused[:, 3], at[:, 3]) and fusion.gaps == 0


def test_a_silent_translation_is_bridged_by_the_heading_odometry():
    gt = truth(60)
    wheels = dead_reckoned(gt, 1.0, 0.0)
    vo = gt[::25]
    vo = vo[(vo[:, 0] < 20 * S) | (vo[:, 0] > 26 * S)]   # 6 s without a pair
    fused, fusion = fuse(wheels, vo)
    assert fusion.gaps == 1
    end = gt[gt[:, 0] == vo[-1, 0]][0]
    assert math.hypot(fused[-1, 1] - end[1], fused[-1, 2] - end[2]) < 0.01


def test_a_coasting_translation_is_not_taken_for_motion():
    # 5 m east at 0.25 m/s, a quarter turn on the spot from 20 to 25 s, then north. The visual
    # odometry has lost its track through the turn and coasts on east at the last velocity, its
    # covariance growing each pair, then tracks again from where it coasted to.
    t = np.arange(0, 40, 1 / 50)
    yaw = np.clip((t - 20) / 5, 0, 1) * math.pi / 2
    x = 0.25 * np.minimum(t, 20)
    y = 0.25 * np.clip(t - 25, 0, None)
    gt = np.stack([(t * S).round(), x, y, yaw], axis=1)
    vo = gt[::25].copy()
    coasting = (vo[:, 0] > 20 * S) & (vo[:, 0] <= 25 * S)
    drift = 0.125 * np.cumsum(coasting)                 # 0.125 m a pair, east
    vo[:, 1] += drift
    measured = ~coasting
    history = HeadingHistory(int(60 * S))
    fusion = HeadingDistanceFusion(history, int(2 * S))
    out, j = [], 0
    for row, m in zip(vo, measured):
        while j < len(gt) and gt[j, 0] <= row[0]:
            history.add((int(gt[j, 0]), *gt[j, 1:]))
            j += 1
        out.append(fusion.step((int(row[0]), *row[1:]), bool(m)))
    end = gt[::25][-1]
    assert fusion.coasted == coasting.sum() == 10 and fusion.gaps == 0
    assert math.hypot(out[-1][1] - end[1], out[-1][2] - end[2]) < 0.01
    phantom, _ = fuse(gt, vo)                            # the same samples, all taken as measured
    assert math.hypot(phantom[-1, 1] - end[1], phantom[-1, 2] - end[2]) > 1.0


def test_the_history_interpolates_the_heading_across_the_wrap():
    h = HeadingHistory(10 * S)
    h.add((0, 0.0, 0.0, math.pi - 0.1))
    h.add((S, 1.0, 0.0, -math.pi + 0.1))
    assert not h.add((S, 5.0, 0.0, 0.0))               # a repeated stamp is refused
    _, x, _, yaw = h.at(S // 2)
    assert x == pytest.approx(0.5) and abs(abs(yaw) - math.pi) < 1e-9
    assert h.covers(S // 3) and not h.covers(2 * S)


def odometry(stamp: int, frame: str, x: float, y: float, yaw: float) -> Odometry:
    return Odometry(header=Header(stamp=stamp, frame_id=frame), child_frame_id="base_link",
                    pose=PoseWithCovariance(pose=Pose(position=Vector3(x=x, y=y), orientation=Quaternion.from_yaw(yaw))))


LAUNCH = """
plugins:
  - name: fusion
    plugin: odometry_fusion
    remap: {heading: odom, translation: stereo/odom, odom: fused/odom}
"""


def test_the_plugin_publishes_at_the_translations_stamps_once_the_heading_covers_them(tmp_path, namespace):
    port = bus.free_port()
    with launched(tmp_path, namespace, port, LAUNCH, "fusion") as run:
        got = Collector(run.session, f"{namespace}/fused/odom", Odometry)
        put = lambda key, msg: run.session.put(f"{namespace}/{key}", codec.encode(msg))
        gt = truth(10)
        wheels, vo = dead_reckoned(gt, 1.05, 0.0), dead_reckoned(gt, 1.0, 0.02)[::25]
        for row in vo[:4]:                    # the translation ahead of any heading: held
            put("stereo/odom", odometry(int(row[0]), "visual_odom", *row[1:]))
        put("stereo/odom", odometry(int(vo[1, 0]), "visual_odom", 0.0, 0.0, 0.0))   # stale: dropped
        for k, row in enumerate(wheels):
            put("odom", odometry(int(row[0]), "odom", *row[1:]))
            if k % 100 == 99:
                time.sleep(0.05)              # paced: a loaded machine's plugin must not drop the burst
        for row in vo[4:]:
            put("stereo/odom", odometry(int(row[0]), "visual_odom", *row[1:]))
        wait_for(lambda: len(got) >= len(vo) - 1, timeout=10, what="a fused pose per translation sample")
        stamps = [m.header.stamp for m in got.items]
        assert stamps == [int(s) for s in vo[:len(stamps), 0]]
        assert got.items[0].header.frame_id == "fused_odom"
        last = got.items[-1]
        end = gt[gt[:, 0] == stamps[-1]][0]
        assert math.hypot(last.pose.pose.position.x - end[1], last.pose.pose.position.y - end[2]) < 0.01
        assert last.pose.pose.orientation.yaw() == pytest.approx(end[3], abs=1e-6)
    assert "not after the last" in run.out


def _odometry(stamp: int, pose) -> Odometry:
    x, y, z = pose.translation
    qx, qy, qz, qw = pose.rotation
    return Odometry(header=Header(stamp=stamp, frame_id="visual_odom"), child_frame_id="base_link",
                    pose=PoseWithCovariance(pose=Pose(position=Vector3(x=x, y=y, z=z),
                                                      orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))))


def test_a_visual_odometry_that_rolled_over_still_gives_its_distance():
    """One bad pair rolls the visual odometry's attitude over by 150° (seen on nav_sparse): its later
    relative motions are right, but its poses now lie in a tumbled frame. The fused track takes each
    sample's motion in the source's own body frame, so the distance stays the truth's; the planar
    projection of the tumbled poses (how the fusion read them before) is metres off."""
    from sojourn.core.transforms import RigidTransform, quat_from_rpy
    from sojourn.plugins.odometry_fusion import body_step

    gt = truth(80)
    vo_truth = gt[::25]
    poses = [RigidTransform.from_xyz_yaw(x, y, 0.0, yaw) for _, x, y, yaw in vo_truth]
    k = len(poses) // 3
    tumble = RigidTransform(np.zeros(3), quat_from_rpy(math.radians(150), math.radians(-20), 0.0))
    bad = poses[:k] + [poses[k] @ tumble @ poses[k].inverse() @ p for p in poses[k:]]
    msgs = [_odometry(int(s), p) for s, p in zip(vo_truth[:, 0], bad)]
    for i in range(k + 1, len(bad)):        # the relative motions after the bad pair are the truth's
        assert np.allclose(body_step(msgs[i - 1], msgs[i]), (poses[i - 1].inverse() @ poses[i]).translation, atol=1e-9)

    def run(with_motion: bool) -> np.ndarray:
        history = HeadingHistory(int(90 * S))
        for row in gt:
            history.add((int(row[0]), *row[1:]))
        fusion = HeadingDistanceFusion(history, int(2 * S))
        out = []
        for i, m in enumerate(msgs):
            p = m.pose.pose
            motion = (msgs[i - 1].header.stamp, body_step(msgs[i - 1], m)) if with_motion and i else None
            out.append(fusion.step((m.header.stamp, p.position.x, p.position.y, p.orientation.yaw()), True, motion))
        return np.array(out)

    end = vo_truth[-1]
    fused, planar_only = run(True), run(False)
    assert math.hypot(fused[-1, 1] - end[1], fused[-1, 2] - end[2]) < 0.02
    assert math.hypot(planar_only[-1, 1] - end[1], planar_only[-1, 2] - end[2]) > 1.0


def test_a_step_up_a_slope_counts_its_horizontal_part():
    from sojourn.plugins.odometry_fusion import levelled

    pitch = math.radians(20)               # nose down in ROS's sense is positive pitch: driving downhill
    x, y = levelled(np.array([1.0, 0.0, 0.0]), 0.0, pitch)
    assert x == pytest.approx(math.cos(pitch)) and y == pytest.approx(0.0)
    x, y = levelled(np.array([0.0, 1.0, 0.0]), math.radians(30), 0.0)
    assert x == pytest.approx(0.0) and y == pytest.approx(math.cos(math.radians(30)))
