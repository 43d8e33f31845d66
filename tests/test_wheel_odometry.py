"""Wheel odometry (thesis §3.1): exact arcs, straight lines, turns on the spot, the covariance
model, time going backwards; and the plugin as a real process over real Zenoh."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from conftest import launched, wait_for
from sojourn.core import codec
from sojourn.core.tf import TfListener
from sojourn.plugins.sojourner import STEER_JOINTS, WHEEL_JOINTS, RoverGeometry
from sojourn.plugins.wheel_odometry import WheelOdometry
from sojourn.plugins.wheel_odometry.odometry import DeadReckoning, NoiseModel, Update, arc
from sojourn.schemas import Header, JointState, Odometry

GEO = RoverGeometry()
S = 1_000_000_000  # ns per second


def arc_angles(radius: float, angle: float, geo: RoverGeometry = GEO) -> tuple[float, float]:
    """Wheel angles (rad) that drive an arc of signed ``radius`` (positive: centre on the left)
    through heading change ``angle``: eqs. 3.2 and 3.4 solved for the wheel travel."""
    return ((radius - geo.l3 / 2) * angle / geo.wheel_radius, (radius + geo.l3 / 2) * angle / geo.wheel_radius)


def arc_end(radius: float, angle: float) -> tuple[float, float, float]:
    """Where that arc ends, from the origin heading +x: on the circle about (0, radius)."""
    return radius * math.sin(angle), radius * (1 - math.cos(angle)), angle


def drive(dr: DeadReckoning, left: float, right: float, steps: int, t0: int = S, dt: int = S // 100) -> None:
    """Feed ``steps`` evenly spaced samples from the current angles to (left, right) more."""
    l0, r0 = dr._angles if dr._angles else (0.0, 0.0)
    if dr.stamp is None:
        assert dr.update(l0, r0, t0) is Update.INIT
    t = dr.stamp
    for i in range(1, steps + 1):
        assert dr.update(l0 + left * i / steps, r0 + right * i / steps, t + i * dt) is Update.MOVED


def pose(dr: DeadReckoning) -> np.ndarray:
    return np.array([dr.x, dr.y, dr.yaw])


# --- exact arcs ---------------------------------------------------------------------------------

ARCS = [(1.0, math.pi / 2), (-2.5, -math.pi / 2), (1.0, -math.pi / 2),   # left, right, reversing
        (0.1, math.pi / 2)]                                              # inner wheel runs backwards


@pytest.mark.parametrize("radius, angle", ARCS)
def test_quarter_circle_in_one_step_is_exact(radius, angle):
    dr = DeadReckoning(GEO)
    assert dr.update(0.0, 0.0, S) is Update.INIT
    assert dr.update(*arc_angles(radius, angle), 3 * S) is Update.MOVED
    assert np.allclose(pose(dr), arc_end(radius, angle), rtol=0, atol=1e-9)
    assert math.isclose(dr.v, radius * angle / 2) and math.isclose(dr.omega, angle / 2)   # (3.11), (3.12) over 2 s
    assert math.isclose(dr.distance, abs(radius * angle))


@pytest.mark.parametrize("radius, angle", ARCS)
def test_quarter_circle_in_many_small_steps(radius, angle):
    dr = DeadReckoning(GEO)
    drive(dr, *arc_angles(radius, angle), steps=2000)
    assert np.allclose(pose(dr), arc_end(radius, angle), rtol=0, atol=1e-6)
    assert math.isclose(dr.omega, angle / 20, rel_tol=1e-9)   # 2000 steps of 10 ms


def test_full_circle_returns_to_start():
    dr = DeadReckoning(GEO)
    drive(dr, *arc_angles(1.5, 2 * math.pi), steps=3600)
    assert np.allclose(pose(dr), 0.0, atol=1e-9)
    assert math.isclose(dr.distance, 2 * math.pi * 1.5)


# --- straight lines and turns on the spot -------------------------------------------------------

@pytest.mark.parametrize("metres", [2.0, -1.5])
def test_straight_line_forward_and_backward(metres):
    dr = DeadReckoning(GEO)
    a = metres / GEO.wheel_radius
    drive(dr, a, a, steps=50)
    assert np.allclose(pose(dr), [metres, 0.0, 0.0], rtol=0, atol=1e-12)
    assert math.isclose(dr.v, metres / 0.5) and dr.omega == 0.0


def test_turn_on_the_spot_is_pure_rotation():
    dr = DeadReckoning(GEO)
    turn = 3 * math.pi / 4
    a = GEO.l3 / 2 * turn / GEO.wheel_radius   # Δd_l = −Δd_r, so Δd = 0 (3.1)
    drive(dr, -a, a, steps=7)
    assert dr.x == 0.0 and dr.y == 0.0 and dr.distance == 0.0
    assert math.isclose(dr.yaw, turn) and dr.v == 0.0
    drive(dr, -a, a, steps=7)                  # 3π/2 in all: the heading is wrapped to −π/2
    assert math.isclose(dr.yaw, -math.pi / 2)


def test_radius_scale_models_a_calibration_error():
    dr = DeadReckoning(GEO, radius_scale=1.02)
    a = 1.0 / GEO.wheel_radius
    drive(dr, a, a, steps=10)
    assert math.isclose(dr.x, 1.02)
    with pytest.raises(ValueError):
        DeadReckoning(GEO, radius_scale=0.0)


# --- samples that carry no motion -----------------------------------------------------------------

def test_first_sample_initialises_and_a_repeated_stamp_is_ignored():
    dr = DeadReckoning(GEO)
    assert dr.update(123.0, -45.0, 5 * S) is Update.INIT      # any encoder offset: no motion
    assert np.all(pose(dr) == 0.0)
    a = 0.5 / GEO.wheel_radius
    assert dr.update(123.0 + a, -45.0 + a, 5 * S) is Update.STALE
    assert dr.x == 0.0
    assert dr.update(123.0 + 2 * a, -45.0 + 2 * a, 6 * S) is Update.MOVED   # the stale sample's travel counts now
    assert math.isclose(dr.x, 1.0) and math.isclose(dr.v, 1.0)
    with pytest.raises(ValueError):
        dr.update(math.nan, 0.0, 7 * S)


def test_time_going_backwards_resets_cleanly():
    dr = DeadReckoning(GEO)
    drive(dr, *arc_angles(1.0, 1.0), steps=20, t0=10 * S)
    assert dr.x > 0 and dr.cov.trace() > 0
    assert dr.update(3.0, 4.0, 2 * S) is Update.RESET         # e.g. a simulation restarted
    assert np.all(pose(dr) == 0.0) and np.all(dr.cov == 0.0) and dr.distance == 0.0
    assert dr.v == 0.0 and dr.omega == 0.0 and dr.resets == 1
    a = 1.0 / GEO.wheel_radius
    assert dr.update(3.0 + a, 4.0 + a, 3 * S) is Update.MOVED  # measured from the new reference
    assert np.allclose(pose(dr), [1.0, 0.0, 0.0])


# --- covariance -----------------------------------------------------------------------------------

def test_covariance_grows_with_distance_and_turning():
    dr = DeadReckoning(GEO)
    dr.update(0.0, 0.0, S)
    left, right = arc_angles(0.8, 2 * math.pi)
    traces = []
    for i in range(1, 201):
        dr.update(left * i / 200, right * i / 200, S + i * S // 50)
        traces.append(dr.cov.trace())
        assert np.allclose(dr.cov, dr.cov.T) and np.linalg.eigvalsh(dr.cov).min() > -1e-15
    assert np.all(np.diff(traces) > 0)
    turning = DeadReckoning(GEO)
    a = GEO.l3 / 2 / GEO.wheel_radius
    drive(turning, -a, a, steps=10)                            # 1 rad on the spot: heading only
    assert math.isclose(turning.cov[2, 2], NoiseModel().turn_sigma**2) and turning.cov[0, 0] == 0.0


def test_straight_line_covariance_is_a_random_walk_independent_of_the_sample_rate():
    n, metres = NoiseModel(distance_sigma=0.1, drift_sigma=0.03), 4.0
    a = metres / GEO.wheel_radius
    coarse, fine = DeadReckoning(GEO, noise=n), DeadReckoning(GEO, noise=n)
    drive(coarse, a, a, steps=1)
    drive(fine, a, a, steps=400)
    for dr in (coarse, fine):
        assert math.isclose(dr.cov[0, 0], n.distance_sigma**2 * metres)   # σ_x = 0.1 m · √4
        assert math.isclose(dr.cov[2, 2], n.drift_sigma**2 * metres)
    # Heading uncertainty spreads sideways as the rover drives on: y grows like d³.
    assert math.isclose(fine.cov[1, 1], n.drift_sigma**2 * metres**3 / 3, rel_tol=1e-3)
    assert fine.cov[1, 1] > 0 and coarse.cov[1, 1] > 0


@pytest.mark.parametrize("dd, dpsi", [(0.3, 0.4), (0.2, -1e-6), (-0.1, 2.5), (0.0, 0.7), (0.5, 0.0)])
def test_jacobians_match_finite_differences(dd, dpsi):
    args, eps = np.array([1.0, -2.0, 0.6, dd, dpsi]), 1e-6
    _, F, G = arc(*args)
    numeric = np.empty((3, 5))
    for j in range(5):
        step = np.eye(5)[j] * eps
        numeric[:, j] = (np.array(arc(*(args + step))[0]) - np.array(arc(*(args - step))[0])) / (2 * eps)
    assert np.allclose(np.hstack([F, G]), numeric, atol=1e-8)


def test_six_by_six_covariances():
    dr = DeadReckoning(GEO, noise=NoiseModel(linear_sigma=0.2, angular_sigma=0.3))
    drive(dr, *arc_angles(1.0, 1.0), steps=10)
    P = dr.pose_covariance()
    assert P.shape == (6, 6) and np.array_equal(P[np.ix_([0, 1, 5], [0, 1, 5])], dr.cov)
    assert P[2, 2] == P[3, 3] == P[4, 4] > 1e3 and P[0, 2] == 0.0
    assert np.allclose(np.diag(dr.twist_covariance())[[0, 1, 5]], [0.04, 0.04, 0.09])


# --- the plugin as a process --------------------------------------------------------------------

LAUNCH = """
sigint_timeout_s: 3
plugins:
  - name: odometry
    plugin: sojourn.plugins.wheel_odometry:WheelOdometry
    params: {{drift_sigma: 0.05}}
"""


def test_plugin_over_zenoh_publishes_odometry_and_tf(tmp_path, namespace, port):
    assert WheelOdometry.description().startswith("Dead-reckoning odometry")
    with launched(tmp_path, namespace, port, LAUNCH.format(), "odometry") as run:
        session = run.session
        got, lock = [], threading.Lock()

        def on_odom(sample):
            with lock:
                got.append(codec.decode(sample.payload.to_bytes(), Odometry))
        sub = session.declare_subscriber(f"{namespace}/odom", on_odom)
        tf = TfListener(session, namespace)

        names = [*WHEEL_JOINTS, *STEER_JOINTS]               # the middle wheels found by name
        left_i, right_i = names.index("wheel_middle_left"), names.index("wheel_middle_right")
        key = f"{namespace}/joint_states"
        t0, steps, (left, right) = 1000 * S, 40, arc_angles(1.0, math.pi / 2)
        session.put(key, codec.encode(JointState(header=Header(stamp=t0 - S), name=["steer_front_left"],
                                                 position=np.zeros(1))))   # no middle wheels: ignored
        for i in range(steps + 1):
            q = np.zeros(len(names))
            q[left_i], q[right_i] = left * i / steps, right * i / steps
            session.put(key, codec.encode(JointState(header=Header(stamp=t0 + i * S // 20), name=names, position=q)))
        last = t0 + steps * S // 20
        wait_for(lambda: any(o.header.stamp == last for o in list(got)), timeout=10, what="the last odometry")
        with lock:
            stamps = [o.header.stamp for o in got]
            end = next(o for o in got if o.header.stamp == last)
        assert stamps == [t0 + i * S // 20 for i in range(steps + 1)]   # one per sample, in order, from t0
        assert end.header.frame_id == "odom" and end.child_frame_id == "base_link"
        p = end.pose.pose
        assert np.allclose([p.position.x, p.position.y, p.orientation.yaw()], arc_end(1.0, math.pi / 2), atol=1e-9)
        assert math.isclose(end.twist.twist.angular.z, math.pi / 2 / 2)    # 40 steps of 50 ms: 2 s
        assert math.isclose(end.twist.twist.linear.x, math.pi / 2 / 2)
        cov = end.pose.covariance
        assert cov.shape == (6, 6) and cov[0, 0] > 0 and cov[5, 5] > 0 and end.twist.covariance[0, 0] > 0

        t = tf.lookup("odom", "base_link", last, timeout_s=3)
        assert np.allclose(t.translation, [1.0, 1.0, 0.0], atol=1e-9) and math.isclose(t.yaw, math.pi / 2)
        tf.close()
        sub.undeclare()
    assert run.proc.returncode == 0, run.out
    assert run.out.count("ignoring joint states without") == 1, run.out
