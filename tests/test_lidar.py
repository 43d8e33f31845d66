"""The simulated lidar: beams cast from the TF pose into the world, as a unit and as a real process."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from conftest import Collector, GroundTruth, launched, wait_for
from test_mars_world import TINY, tiny_world
from sojourn.core.tf import TfListener
from sojourn.core.transforms import RigidTransform, quat_from_rpy
from sojourn.plugins.lidar import Lidar, cast_scan
from sojourn.plugins.mars_world import DEFAULT_WORLD, build_meshes, height_at, load_world, raycasting_scene
from sojourn.schemas import LaserScan

ROCK, ROCK_R = np.array([5.0, 0.0, 0.0]), 1.0  # TINY's rock: a sphere centred on the flat ground


def expected(lidar_in_world: RigidTransform) -> tuple[float, float]:
    """Range and bearing (in the lidar's frame) of the beam aimed at the rock's centre, for a
    level lidar: the rock's section at the lidar's height is a circle."""
    o = lidar_in_world.translation
    section = math.sqrt(ROCK_R**2 - (o[2] - ROCK[2]) ** 2)
    d = ROCK[:2] - o[:2]
    return float(np.hypot(*d)) - section, math.atan2(d[1], d[0]) - lidar_in_world.yaw


def nearest(ranges: np.ndarray, bearings: np.ndarray) -> tuple[float, float]:
    i = int(np.nanargmin(np.where(np.isfinite(ranges), ranges, np.nan)))
    return float(ranges[i]), float(bearings[i])


def test_cast_scan_sees_the_rock_at_its_range_and_bearing_and_follows_the_sensor_tilt(tmp_path):
    scene = raycasting_scene(build_meshes(tiny_world(tmp_path)))
    bearings = np.linspace(-math.pi / 2, math.pi / 2, 1000)
    sensor = RigidTransform.from_xyz_yaw(1.0, 2.0, 0.3, math.radians(-20))
    r, b = nearest(cast_scan(scene, sensor, bearings), bearings)
    want_r, want_b = expected(sensor)
    assert r == pytest.approx(want_r, abs=0.01) and b == pytest.approx(want_b, abs=math.radians(0.2))
    # Pitched down 10°, the beams meet the flat ground ahead, at height / sin(10°) straight on.
    pitched = RigidTransform(np.array([-5.0, 0.0, 0.3]), quat_from_rpy(0, math.radians(10), 0))
    ahead = cast_scan(scene, pitched, np.array([0.0]))[0]
    assert ahead == pytest.approx(0.3 / math.sin(math.radians(10)), rel=1e-4)


def test_in_the_default_world_the_start_pose_sees_rocks_beyond_the_clear_circle():
    cfg = load_world(DEFAULT_WORLD)
    scene = raycasting_scene(build_meshes(cfg))
    p = Lidar.Params()
    base = RigidTransform.from_xyz_yaw(0.0, 0.0, height_at(cfg, 0.0, 0.0) + 0.065, 0.0)
    lidar = base @ RigidTransform(np.array(p.mount_xyz), quat_from_rpy(*p.mount_rpy))
    ranges = cast_scan(scene, lidar, np.linspace(-math.pi / 2, math.pi / 2, p.samples))
    seen = ranges[ranges < p.range_max]
    assert len(seen) > 300  # the rock field's rocks and rises
    assert seen.min() > cfg.clear[0].radius - p.mount_xyz[0]  # nothing in the start's clear circle


LAUNCH = """
sigint_timeout_s: 3
plugins:
  - {{name: tf, plugin: tf}}
  - name: lidar
    plugin: sojourn.plugins.lidar:Lidar
    params: {{world: {world}, rate_hz: 10, seed: 4}}
"""


def test_lidar_process_scans_the_rock_from_the_ground_truth_pose(tmp_path, namespace, port):
    world = tmp_path / "tiny.yaml"
    world.write_text(TINY)
    with launched(tmp_path, namespace, port, LAUNCH.format(world=world), "tf", "lidar") as run:
        session = run.session
        scans = Collector(session, f"{namespace}/scan", LaserScan)
        tf = TfListener(session, namespace)
        mount = tf.lookup("base_link", "lidar_link", timeout_s=5)  # latched static transform
        p = Lidar.Params()
        assert mount.almost_equal(RigidTransform(np.array(p.mount_xyz), quat_from_rpy(*p.mount_rpy)))
        time.sleep(0.4)
        assert len(scans) == 0  # no pose yet: no scan

        base = RigidTransform.from_xyz_yaw(1.0, 2.0, 0.065, math.radians(30))
        run.defer(GroundTruth(session, namespace, base).stop)  # the simulator's ground truth, at 50 Hz
        wait_for(lambda: len(scans) >= 3, timeout=10, what="three scans")
        scan = scans.items[-1]
        assert scan.header.frame_id == "lidar_link" and len(scan.ranges) == 1000
        assert scan.angle_min == pytest.approx(-math.pi / 2) and scan.angle_max == pytest.approx(math.pi / 2)
        assert scan.range_min == 0.15 and scan.range_max == 12.0
        # Level above flat ground, only the rock returns; the rest is inf (beyond range_max).
        hits = np.isfinite(scan.ranges)
        assert 100 < hits.sum() < 200 and np.all(np.isposinf(scan.ranges[~hits]))
        r, b = nearest(scan.ranges, scan.bearings())
        want_r, want_b = expected(base @ mount)
        assert r == pytest.approx(want_r, abs=0.04) and b == pytest.approx(want_b, abs=math.radians(1))
        # The noise is there: σ ≈ 1 cm between two scans of the same still scene.
        a, c = (s.ranges[hits] for s in scans.items[-2:])
        assert 0.005 < np.std(a - c) / math.sqrt(2) < 0.02
    assert run.out.count("skipping scans") == 1, run.out  # logged once while there was no pose
