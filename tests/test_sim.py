"""The DART rover simulator: its physics core in process (drive straight, arc, turn in place, Mars
gravity, a static mesh in the way), and the `Sim` plugin as a real process on the bus.

Measured at the 1 ms step used here (ODE contacts, flat ground, μ = 1): straight drive at
ω = 2 rad/s reaches ω·r = 0.130 m/s to 0.1 % with no measurable heading or lateral drift; an
arc of v = 0.1 m/s, ω = 0.2 rad/s yaws at ≈0.205 rad/s (+2 %); an in-place turn commanded at
0.3 rad/s yaws at ≈0.335 rad/s (+12 %: the 6 cm wide wheels scrub) and its base_link moves < 1 mm.
The tolerances below leave room over those numbers.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from conftest import wait_for
from sojourn.plugins.rover_controller.kinematics import wheel_commands
from sojourn.plugins.sim.physics import RoverPhysics
from sojourn.plugins.sojourner import STEER_JOINTS, WHEEL_JOINTS, RoverGeometry

G = RoverGeometry()


def settled(**kw) -> RoverPhysics:
    p = RoverPhysics(**kw)
    p.run(0.3)   # the rover drops 2 mm onto the ground and comes to rest
    return p


def yaw_change(a, b) -> float:
    return math.remainder(b.yaw - a.yaw, 2 * math.pi)


def test_the_rover_model_weighs_about_11_5_kg_and_rests_on_its_six_wheels():
    p = settled()
    assert p.rover.getMass() == pytest.approx(11.5, abs=0.1)
    gt = p.ground_truth()
    assert gt.position[2] == pytest.approx(G.wheel_radius, abs=0.002)   # base_link at axle height
    assert abs(gt.yaw) < 1e-6 and np.linalg.norm(gt.linear) < 1e-3


def test_gravity_is_mars_by_default():
    p = RoverPhysics()
    assert np.allclose(p.world.getGravity(), (0, 0, -3.71))
    p.reset_pose(0, 0, 0, z=1.0)           # in free fall for 0.2 s: z drops by g·t²/2
    p.run(0.2)
    assert 1.0 - p.ground_truth().position[2] == pytest.approx(0.5 * 3.71 * 0.2 ** 2, rel=0.02)


@pytest.mark.parametrize("yaw", [0.0, 2.0])
def test_equal_wheel_speeds_drive_straight_at_omega_times_r(yaw):
    p = settled(start=(1.0, -2.0, yaw))
    w = 2.0
    p.command(np.full(6, w), np.zeros(4))
    p.run(0.5)                                   # accelerate
    a = p.ground_truth()
    p.run(3.0)
    b = p.ground_truth()
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    d = b.position[:2] - a.position[:2]
    assert float(d @ heading) / 3.0 == pytest.approx(w * G.wheel_radius, rel=0.02)
    assert abs(heading[0] * d[1] - heading[1] * d[0]) < 0.005      # lateral drift over ~0.4 m
    assert abs(yaw_change(a, b)) < 0.005 and abs(b.yaw - yaw) < 0.01
    assert b.linear[0] == pytest.approx(w * G.wheel_radius, rel=0.02)
    names, position, velocity = p.joint_states()
    assert names == list(WHEEL_JOINTS + STEER_JOINTS)
    assert np.allclose(velocity[:6], w, atol=0.01) and np.allclose(position[6:], 0, atol=1e-3)


@pytest.mark.parametrize("v,w", [(0.1, 0.2), (0.1, -0.2), (-0.1, 0.2)])
def test_the_controllers_arc_gives_its_yaw_rate(v, w):
    wheels, steering, _ = wheel_commands(v, w, G)
    p = settled()
    p.command(wheels, steering)
    p.run(1.0)                                   # steering reaches its angles, wheels their speed
    names, position, _ = p.joint_states()
    assert np.allclose(position[6:], steering, atol=0.01)
    a = p.ground_truth()
    p.run(3.0)
    b = p.ground_truth()
    expected = w if v > 0 else -w                # reversing yaws at −ω (see kinematics' docstring)
    assert yaw_change(a, b) / 3.0 == pytest.approx(expected, rel=0.06)
    assert b.linear[0] == pytest.approx(v, rel=0.06)
    assert abs(b.linear[1]) < 0.01               # no side slip on an arc the kinematics allows


def test_an_in_place_turn_turns_in_place():
    wheels, steering, turn = wheel_commands(0.0, 0.3, G)
    p = settled()
    start_xy = p.ground_truth().position[:2]
    p.command(wheels, steering)
    p.run(1.0)
    a = p.ground_truth()
    p.run(4.0)
    b = p.ground_truth()
    assert yaw_change(a, b) / 4.0 == pytest.approx(0.3, rel=0.15)
    assert np.linalg.norm(b.position[:2] - start_xy) < 0.01      # after turning ~1.3 rad


def test_link_transforms_are_dart_s():
    from sojourn.core.transforms import RigidTransform
    p = settled()
    p.command(np.full(6, 2.0), [0.3, -0.2, 0.5, -0.6])
    p.run(0.5)
    moving, welded = p.link_transforms(welded=False), p.link_transforms(welded=True)
    assert {c for _, c, _, _ in welded} == {"solar_panel", "sensor_mount"} and len(moving) == 12
    for parent, child, t, q in moving + welded:
        body = p.rover.getBodyNode(child)
        assert body.getParentBodyNode().getName() == parent
        dart_tf = RigidTransform.from_matrix(np.asarray(body.getRelativeTransform().matrix()))
        assert RigidTransform(t, q).almost_equal(dart_tf, atol=1e-9), child


def test_a_static_mesh_stops_the_rover(tmp_path):
    """The hook for the world generator's rocks: an OBJ cube 0.5 m ahead is solid."""
    v = [(x, y, z) for x in (-0.2, 0.2) for y in (-0.5, 0.5) for z in (0.0, 0.4)]
    faces = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    obj = tmp_path / "rock.obj"
    obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in v)
                   + "".join(f"f {a} {b} {c}\nf {a} {c} {d}\n" for a, b, c, d in faces))
    p = RoverPhysics()
    p.add_static_mesh(obj, xyz=(0.7, 0.0, 0.0))
    p.run(0.3)
    p.command(np.full(6, 3.0), np.zeros(4))
    p.run(5.0)                                   # 0.98 m unobstructed
    x = p.ground_truth().position[0]
    assert 0.1 < x < 0.5 - 0.2                   # the front (wheels, sensor mount) stops at the face


SIM_LAUNCH = """
sigint_timeout_s: 5
clock: sim          # the simulator ignores it: it is the source of sim time
plugins:
  - name: sim
    plugin: sojourn.plugins.sim:Sim
    params: {{real_time_factor: 0.5, publish_hz: 50, start_x: 5.0, start_y: 1.0}}
"""


def test_sim_plugin_drives_on_the_bus_and_publishes_clock_ground_truth_joints_and_tf(tmp_path, namespace, port):
    from conftest import Collector, launched

    from sojourn.core import codec
    from sojourn.plugins.sojourner import DriveCommand
    from sojourn.schemas import Clock, JointState, Odometry, TFMessage

    with launched(tmp_path, namespace, port, SIM_LAUNCH.format(), "sim") as run:
        session = run.session
        clocks = Collector(session, f"{namespace}/clock", Clock)
        truth = Collector(session, f"{namespace}/ground_truth", Odometry)
        joints = Collector(session, f"{namespace}/joint_states", JointState)
        tf = Collector(session, f"{namespace}/tf", TFMessage)
        wait_for(lambda: len(truth) >= 5, timeout=15, what="ground truth")
        x0 = truth.items[-1].pose.pose.position.x
        wall_a, sim_a = time.monotonic(), clocks.items[-1].clock
        assert x0 == pytest.approx(5.0, abs=0.01)
        pub = session.declare_publisher(f"{namespace}/drive")
        stop = threading.Event()

        def drive():
            while not stop.is_set():
                pub.put(codec.encode(DriveCommand(wheel_velocity=np.full(6, 2.0), steering_angle=np.zeros(4))))
                time.sleep(0.05)
        threading.Thread(target=drive, daemon=True).start()
        try:
            wait_for(lambda: truth.items[-1].pose.pose.position.x > x0 + 0.1, timeout=15,
                     what="the rover to drive 10 cm forward")
        finally:
            stop.set()
        odom = truth.items[-1]
        assert odom.header.frame_id == "world" and odom.child_frame_id == "base_link"
        assert abs(odom.pose.pose.position.y - 1.0) < 0.01 and odom.twist.twist.linear.x > 0.1
        wall_b, sim_b = time.monotonic(), clocks.items[-1].clock
        stamps = [c.clock for c in clocks.items]
        assert len(stamps) > 10 and all(b > a for a, b in zip(stamps, stamps[1:]))
        # real_time_factor 0.5: sim time runs at half the wall clock (slower than real time, which
        # any machine can keep: the pacing is what is checked, not the machine's speed).
        assert (sim_b - sim_a) / 1e9 / (wall_b - wall_a) == pytest.approx(0.5, rel=0.25)
        js = joints.items[-1]
        assert js.name == list(WHEEL_JOINTS + STEER_JOINTS) and js.header.stamp > 0
        assert np.allclose(js.velocity[:6], 2.0, atol=0.05)
        pairs = {(t.header.frame_id, t.child_frame_id) for m in tf.items for t in m.transforms}
        assert ("world", "base_link_truth") in pairs and ("bogie_left", "steer_bracket_front_left") in pairs
        assert not any(child == "base_link" for _, child in pairs)   # its parent is the odometry's odom
    assert "Traceback" not in run.out, run.out
