"""The IMU and the gyro-aided odometry: the simulator's IMU against DART's own motion, the gyro's
heading about the vertical and its bias learnt while still, and the odometry plugin as a real
process taking its heading from the gyro instead of scrubbing wheels."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from conftest import Collector, launched, wait_for
from sojourn.core import codec
from sojourn.core.transforms import matrix_from_quat
from sojourn.plugins.sojourner import STEER_JOINTS, WHEEL_JOINTS, RoverGeometry
from sojourn.plugins.wheel_odometry.gyro import GyroConfig, GyroHeading
from sojourn.schemas import Header, Imu, JointState, Odometry, Vector3

S = 1_000_000_000
GEO = RoverGeometry()


# --- the simulator's IMU on DART --------------------------------------------------------------

def test_sim_imu_integrates_to_the_true_turn_where_the_wheels_fall_short():
    from sojourn.plugins.rover_controller.kinematics import wheel_commands
    from sojourn.plugins.sim import Sim
    from sojourn.plugins.sim import make_physics
    from sojourn.plugins.sim.imu import Imu as ImuModelRunner, ImuModel

    physics = make_physics(Sim.Params(step_s=0.002))
    imu = ImuModelRunner(ImuModel(enabled=True, seed=3), np.asarray(physics.world.getGravity()))
    turned, forces, left_right = 0.0, [], []

    def run(v: float, w: float, seconds: float) -> None:
        nonlocal turned
        physics.command(*wheel_commands(v, w, GEO)[:2])
        for _ in range(round(seconds * 50)):
            physics.run(0.02)
            gt = physics.ground_truth()
            R = matrix_from_quat(gt.quaternion)
            sample = imu.sample(gt.time_s, R, R @ gt.linear)
            if sample is not None:
                rate, force, dt = sample
                turned += rate[2] * dt
                forces.append(force)
            names, position, _ = physics.joint_states()
            left_right.append((position[names.index("wheel_middle_left")], position[names.index("wheel_middle_right")]))

    run(0, 0, 1.0)
    yaw0, turned, wheels0 = physics.ground_truth().yaw, 0.0, left_right[-1]
    assert np.allclose(np.mean(forces[-25:], axis=0), [0, 0, 3.71], atol=0.01)   # at rest: +g up, Mars
    run(0, 0.5, 4.0)
    run(0, 0, 1.0)
    true_turn = math.remainder(physics.ground_truth().yaw - yaw0, math.tau)
    (l0, r0), (l1, r1) = wheels0, left_right[-1]
    wheel_turn = ((r1 - r0) - (l1 - l0)) * GEO.wheel_radius / GEO.l3
    assert true_turn > 1.5                                           # a real turn on the spot
    assert abs(turned - true_turn) < math.radians(0.05)              # the gyro: its noise only
    assert true_turn - wheel_turn > math.radians(3)                  # the wheels scrub and miss part


def test_sim_imu_noise_is_seeded():
    from sojourn.plugins.sim.imu import Imu as ImuModelRunner, ImuModel

    def samples(seed):
        imu = ImuModelRunner(ImuModel(enabled=True, seed=seed), np.array([0, 0, -3.71]))
        return [imu.sample(t * 0.02, np.eye(3), np.zeros(3)) for t in range(5)][1:]
    a, b, c = samples(1), samples(1), samples(2)
    assert all(np.array_equal(x[0], y[0]) for x, y in zip(a, b))
    assert not np.array_equal(a[0][0], c[0][0])


# --- the gyro's heading -----------------------------------------------------------------------

def feed(gyro: GyroHeading, t0: int, seconds: float, rate, force=(0, 0, 3.71), hz: int = 50) -> int:
    n = round(seconds * hz)
    for i in range(1, n + 1):
        assert gyro.add(t0 + i * S // hz, rate, force)
    return t0 + n * S // hz


def test_gyro_learns_its_bias_while_still_and_then_turns_true():
    bias = np.array([1e-4, -2e-4, 3e-4])
    gyro = GyroHeading(GyroConfig(noise_density=1e-5, bias_sigma=1e-3))
    assert gyro.add(0, bias, (0, 0, 3.71))
    t = 0
    for _ in range(60):                              # a minute parked, told a second at a time
        t_next = feed(gyro, t, 1, bias)
        assert gyro.covers(t, t_next) and not gyro.covers(t, t_next + 1)
        gyro.still(t, t_next)
        t = t_next
    assert not gyro.covers(0, t)                     # the history keeps the last 5 s
    assert np.allclose(gyro.bias, bias, rtol=1e-3) and gyro.bias_uncertainty() < 2e-6
    t1 = feed(gyro, t, 4, bias + [0, 0, 0.5])        # a turn at 0.5 rad/s for 4 s
    change, var = gyro.change(t, t1)
    assert abs(change - 2.0) < 1e-6 and 0 < var < 1e-8
    half, _ = gyro.change(t, t + 2 * S + S // 100)   # between two samples: interpolated
    assert abs(half - 0.5 * 2.01) < 1e-6


def test_a_rover_that_slides_round_with_its_wheels_stopped_is_not_still():
    """What lost 28° of heading in the navigation benchmark (nav_sparse, on the crater's rim, the
    wheels stopped for a recovery): the body yawed while the wheels said still, and the turn was
    dropped and taken for the bias. A gyro turning faster than still_max_rate is not still."""
    gyro = GyroHeading(GyroConfig(noise_density=1e-5, bias_sigma=1e-3))
    t = feed(gyro, 0, 2, (0, 0, 0))
    assert gyro.still(0, t)                           # parked: still, and the bias learnt as 0
    t1 = feed(gyro, t, 4, (0, 0, 0.05))               # sliding round at 2.9°/s, wheels stopped
    assert not gyro.still(t, t1)
    assert np.allclose(gyro.bias, 0, atol=1e-9)       # not taken for the bias
    change, _ = gyro.change(t, t1)
    assert abs(change - 0.2) < 1e-6                    # the caller counts the turn


def test_the_heading_variance_grows_with_the_square_of_the_time_since_the_bias_was_learnt():
    config = GyroConfig(noise_density=1e-5, bias_sigma=1e-4)
    gyro = GyroHeading(config)
    gyro.add(0, (0, 0, 0), (0, 0, 3.71))
    t, total = 0, 0.0
    for _ in range(100):                             # 100 s driving, asked a second at a time
        t_next = feed(gyro, t, 1, (0, 0, 0.1))
        total += gyro.change(t, t_next)[1]
        t = t_next
    # White noise: nd² T; an unknown constant bias: (σ_b T)², which dominates.
    assert total == pytest.approx(1e-10 * 100 + (1e-4 * 100) ** 2, rel=1e-6)


def test_gyro_heading_is_about_the_vertical_on_a_slope():
    tilt = math.radians(20)                          # nose up on a 20° slope: up leans forward in the body
    up = np.array([math.sin(tilt), 0, math.cos(tilt)])
    gyro = GyroHeading(GyroConfig(bias_sigma=0))
    gyro.add(0, (0, 0, 0), 3.71 * up)
    t = feed(gyro, 0, 5, (0, 0, 0), 3.71 * up)       # the vertical settles (1 s time constant)
    t1 = feed(gyro, t, 2, 0.4 * up, 3.71 * up)       # turning about the world's vertical
    change, _ = gyro.change(t, t1)
    assert abs(change - 0.8) < 1e-3                  # the body-z rate alone would say 0.8 · cos 20° = 0.75
    roll, pitch = gyro.tilt()
    assert abs(roll) < 1e-9 and pitch == pytest.approx(-tilt, abs=1e-4)   # REP-103: nose up is negative


def test_gyro_refuses_bad_samples():
    gyro = GyroHeading()
    assert gyro.add(S, (0, 0, 0), (0, 0, 3.71))
    assert not gyro.add(S, (0, 0, 1), (0, 0, 3.71))             # the same stamp again
    assert not gyro.add(2 * S, (0, math.nan, 0), (0, 0, 3.71))  # not finite
    assert gyro.latest == S
    assert gyro.add(S // 2, (0, 0, 0), (0, 0, 3.71))            # time went backwards: a restart
    assert gyro.latest == S // 2 and not gyro.covers(S // 4, S // 2)
    assert gyro.add(S, (0, 0, 1), (0, 0, 3.71)) and gyro.change(S // 2, S)[0] == pytest.approx(0.5)


# --- the plugin as a process ------------------------------------------------------------------

LAUNCH = """
sigint_timeout_s: 3
plugins:
  - name: odometry
    plugin: sojourn.plugins.wheel_odometry:WheelOdometry
    params: {{heading: gyro, gyro_wait: 10}}
"""


def joint_state(stamp: int, left: float, right: float, moving: bool) -> JointState:
    names = [*WHEEL_JOINTS, *STEER_JOINTS]
    q, v = np.zeros(len(names)), np.full(len(names), 1.0 if moving else 0.0)
    q[names.index("wheel_middle_left")], q[names.index("wheel_middle_right")] = left, right
    return JointState(header=Header(stamp=stamp, frame_id="base_link"), name=names, position=q, velocity=v)


def imu(stamp: int, wz: float, up=(0.0, 0.0, 1.0)) -> Imu:
    ux, uy, uz = (3.71 * u for u in up)
    return Imu(header=Header(stamp=stamp, frame_id="base_link"), angular_velocity=Vector3(z=wz),
               linear_acceleration=Vector3(x=ux, y=uy, z=uz))


@pytest.mark.parametrize("with_imu", [True, False])
def test_odometry_plugin_takes_its_heading_from_the_gyro(tmp_path, namespace, port, with_imu):
    """A turn on the spot of π/2 in 2 s whose wheels show only 80 % of it (scrubbing), the rover
    still turning for 20 ms after its wheels read stopped: with the IMU the estimate turns the
    gyro's π/4 rad/s × 2.02 s (the stop's first interval is not taken as still); its samples arrive
    after the joint states they cover, which wait. Without an IMU the joint states go through on the
    wheels' heading after gyro_wait, said once."""
    with launched(tmp_path, namespace, port, LAUNCH.format(), "odometry") as run:
        session = run.session
        odom = Collector(session, f"{namespace}/odom", Odometry)
        t0, hz, rate = 100 * S, 50, math.pi / 4
        wheel = 0.8 * (math.pi / 2) * GEO.l3 / 2 / GEO.wheel_radius    # each middle wheel's full angle
        stamps = [t0 + i * S // hz for i in range(2 * hz + 11)]          # 2 s turning, then 0.2 s still
        for i, t in enumerate(stamps):
            f = min(i, 2 * hz) / (2 * hz)
            session.put(f"{namespace}/joint_states", codec.encode(joint_state(t, -wheel * f, wheel * f, 0 < i <= 2 * hz)))
            if with_imu:
                session.put(f"{namespace}/imu", codec.encode(imu(t, rate if 0 < i <= 2 * hz + 1 else 0.0)))
            time.sleep(0.002)   # a sensor's pace, not a burst that a congested link may drop
        wait_for(lambda: len(odom) >= len(stamps) - (0 if with_imu else 10), timeout=10, what="the odometry")
        odom.sub.undeclare()
        with odom.lock:
            yaw = odom.items[-1].pose.pose.orientation.yaw()
            order = [o.header.stamp for o in odom.items]
    assert order == sorted(order) and order[0] == t0
    if with_imu:
        assert abs(yaw - rate * 2.02) < 1e-3, yaw
        assert "no IMU samples" not in run.out
    else:
        assert abs(yaw - 0.8 * math.pi / 2) < 1e-3, yaw
        assert run.out.count("no IMU samples cover") == 1, run.out


def test_odometry_plugin_puts_the_accelerometers_tilt_on_tf(tmp_path, namespace, port):
    """tilt: true — parked nose up on a 10° slope, rolled 5° about its x axis: odom → base_link carries that
    roll and pitch (REP-103 signs), the position and heading stay planar."""
    from sojourn.core.tf import TfListener
    from sojourn.core.transforms import rpy_from_quat

    pitch, roll = math.radians(10), math.radians(5)
    up = (math.sin(pitch), math.cos(pitch) * math.sin(roll), math.cos(pitch) * math.cos(roll))
    launch = LAUNCH.replace("gyro_wait: 10}", "gyro_wait: 10, tilt: true}")
    with launched(tmp_path, namespace, port, launch.format(), "odometry") as run:
        session = run.session
        odom = Collector(session, f"{namespace}/odom", Odometry)
        tf = TfListener(session, namespace)
        t0 = 10 * S
        stamps = [t0 + i * S // 50 for i in range(300)]      # 6 s: the vertical's low-pass settles
        for t in stamps:
            session.put(f"{namespace}/joint_states", codec.encode(joint_state(t, 0.0, 0.0, False)))
            session.put(f"{namespace}/imu", codec.encode(imu(t, 0.0, up)))
            time.sleep(0.002)
        wait_for(lambda: len(odom) >= len(stamps), timeout=10, what="the odometry")
        base = tf.lookup("odom", "base_link", stamps[-1], timeout_s=3)
        tf.close()
        odom.sub.undeclare()
        q = odom.items[-1].pose.pose.orientation
    r, p, y = rpy_from_quat(base.rotation)
    assert r == pytest.approx(roll, abs=1e-3) and p == pytest.approx(-pitch, abs=1e-3) and abs(y) < 1e-9
    assert np.allclose(base.translation, 0.0)
    assert np.allclose(rpy_from_quat([q.x, q.y, q.z, q.w]), (r, p, y), atol=1e-9)


def test_tilt_without_the_gyro_is_refused_with_the_reason():
    from pydantic import ValidationError

    from sojourn.plugins.wheel_odometry import WheelOdometry

    with pytest.raises(ValidationError, match="tilt: true needs heading: gyro"):
        WheelOdometry.Params(tilt=True)
    assert WheelOdometry.Params(tilt=True, heading="gyro").tilt


def test_a_turn_on_the_spot_on_a_slope_counts_in_full():
    """Turning on the spot on a 32° slope turns the body about the slope's normal (its own z); the
    yaw a planar odometry carries must turn by what the truth's yaw turns (180°), not by the rate about
    the vertical (153°: what put nav_sparse's goals 6–11 m off)."""
    from scipy.spatial.transform import Rotation

    tilt = np.radians(32.0)
    slope = Rotation.from_euler("y", tilt)                          # the ground's normal tilted 32°
    # The default vertical's filter. From the accelerometer alone, low-passed over 1 s, the tilt lags
    # the turn (0.8° too much here, 6.5° lost in nav_sparse's turn on the crater's wall, where the
    # rover also bounced); turned by the gyro, the vertical keeps up.
    gyro = GyroHeading(GyroConfig(bias_sigma=0))
    rate, hz, seconds = np.radians(25.0), 200, 7.2                 # 180° about the body's z
    t = 0
    for i in range(round(seconds * hz) + 1):
        body = slope * Rotation.from_euler("z", rate * i / hz)     # world ← body
        force = body.inv().apply([0, 0, 3.71])                     # standing: the specific force is up
        assert gyro.add(t, (0, 0, rate if i else 0.0), force)
        t += S // hz
    yaw_truth = np.unwrap([0.0, body.as_euler("ZYX")[0]])[1]
    h_end = gyro.heading                                           # the heading integrated since the start
    start_yaw = slope.as_euler("ZYX")[0]
    assert abs((h_end - (yaw_truth - start_yaw) + np.pi) % (2 * np.pi) - np.pi) < np.radians(0.2), np.degrees(h_end)


def test_a_rover_shaken_by_rocks_keeps_its_vertical_and_heading():
    """Turning on the spot on a 20° slope while the wheels climb a rock every second (0.1 s of a
    0.5 g jolt in a seeded direction): the accelerometer reads the jolts as well as gravity, so a
    vertical pulled hard towards it shakes (3.4° off and the turn 0.7° short with the former 1 s),
    and the turn's yaw rate, which depends on the tilt on a slope, takes that in."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(7)
    slope = Rotation.from_euler("y", np.radians(20.0))
    gyro = GyroHeading(GyroConfig(bias_sigma=0))
    rate, hz, t, worst, jolt = np.radians(25.0), 50, 0, 0.0, np.zeros(3)
    for i in range(round(7.2 * hz) + 1):                             # 180° about the body's z
        body = slope * Rotation.from_euler("z", rate * i / hz)
        if i % hz == 0:
            jolt = rng.normal(size=3)
            jolt *= 0.5 * 3.71 / np.linalg.norm(jolt)
        shake = jolt if i >= hz and i % hz < 5 else 0.0
        assert gyro.add(t, (0, 0, rate if i else 0.0), body.inv().apply(np.array([0, 0, 3.71]) + shake))
        up = body.inv().apply([0, 0, 1])
        worst = max(worst, np.degrees(np.arccos(np.clip(gyro.up @ up, -1, 1))))
        t += S // hz
    yaw_truth = np.unwrap([0.0, body.as_euler("ZYX")[0]])[1] - slope.as_euler("ZYX")[0]
    assert worst < 1.0
    assert abs(np.degrees(math.remainder(gyro.heading - yaw_truth, math.tau))) < 0.2
