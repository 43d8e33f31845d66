"""The rover controller: thesis §6.2 kinematics against hand-computed values, their physics
(steering tangent to the turn circle, wheels moving as one rigid body), and the plugin as a real
process over real Zenoh.

Thesis geometry throughout: l1 = 0.22, l2 = 0.20, l3 = 0.36, wheel radius 0.065 m, ±60°, so the
sharpest curved turn has radius 2·l3/3 = 0.24 m. Arrays: wheels in WHEELS order (fl, ml, rl, fr,
mr, rr); steering in STEERED order (fl, rl, fr, rr).
"""

from __future__ import annotations

import math
import signal
import threading
import time

import numpy as np
import pytest

from conftest import start, wait_for, write_launch
from sojourn.core import bus, codec
from sojourn.plugins.rover_controller.kinematics import TurnClass, classify, min_turn_radius, wheel_commands
from sojourn.plugins.sojourner import STEERED, WHEELS, DriveCommand, RoverGeometry
from sojourn.schemas import Header, Twist, TwistStamped, Vector3

G = RoverGeometry()
R = G.wheel_radius
DEG = math.pi / 180
MIRROR_WHEELS = [3, 4, 5, 0, 1, 2]   # left <-> right in WHEELS order
MIRROR_STEER = [2, 3, 0, 1]          # left <-> right in STEERED order


def test_thesis_geometry():
    assert (G.l1, G.l2, G.l3, G.wheel_radius) == (0.22, 0.20, 0.36, 0.065)
    assert math.isclose(G.max_steer, 60 * DEG) and math.isclose(min_turn_radius(G), 0.24)


# -- Table 6.1 --------------------------------------------------------------------------------

@pytest.mark.parametrize("v, w, turn, v_out, w_out", [
    (0.1, 0.2, TurnClass.LEFT, 0.1, 0.2),                # r_cmd = 0.1/0.2 = 0.5 > 0.24
    (0.1, -0.2, TurnClass.RIGHT, 0.1, -0.2),             # r_cmd = -0.5 < -0.24
    (0.1, 1.0, TurnClass.SHARP_LEFT, 0.1, 0.3 / 0.72),   # r_cmd = 0.1 ∈ (0, 0.24): ω = 3·0.1/(2·0.36)
    (0.1, -1.0, TurnClass.SHARP_RIGHT, 0.1, -0.3 / 0.72),
    (-0.1, 1.0, TurnClass.SHARP_LEFT, -0.1, 0.3 / 0.72),  # reversing: |v| keeps ω's sign
    (-0.1, 0.2, TurnClass.LEFT, -0.1, 0.2),              # r_cmd = |−0.1|/0.2 = +0.5: still left
    (0.0, 0.7, TurnClass.IN_PLACE, 0.0, 0.7),            # r_cmd = 0
    (0.0, -0.7, TurnClass.IN_PLACE, 0.0, -0.7),
    (0.3, 0.0, TurnClass.NONE, 0.3, 0.0),
    (-0.3, 0.0, TurnClass.NONE, -0.3, 0.0),
    (0.0, 0.0, TurnClass.NONE, 0.0, 0.0),                # no command: stand still
    (0.1, 5e-324, TurnClass.NONE, 0.1, 0.0),             # |v|/ω overflows: a straight line
])
def test_classify(v, w, turn, v_out, w_out):
    got = classify(v, w, G)
    assert got[0] is turn and got[1:] == pytest.approx((v_out, w_out), abs=1e-15)


def test_classify_boundary_is_a_plain_turn_and_continuous():
    r_min = min_turn_radius(G)
    for w in (0.5, -0.5):
        v = r_min * abs(w)  # r_cmd = ±r_min exactly (multiplying by 0.5 is exact)
        turn, _, w_out = classify(v, w, G)
        assert turn is (TurnClass.LEFT if w > 0 else TurnClass.RIGHT) and w_out == w
        # Just inside, the sharp-turn override asks for the same ω: no jump across the boundary.
        inside = classify(v, w * (1 + 1e-9), G)
        assert inside[0] is (TurnClass.SHARP_LEFT if w > 0 else TurnClass.SHARP_RIGHT)
        assert inside[2] == pytest.approx(w, rel=1e-12)
        for a, b in zip(wheel_commands(v, w, G)[:2], wheel_commands(v, w * (1 + 1e-9), G)[:2]):
            np.testing.assert_allclose(a, b, atol=1e-9)


def test_classify_rejects_non_finite():
    for v, w in ((math.nan, 0.1), (0.1, math.inf)):
        with pytest.raises(ValueError):
            classify(v, w, G)


# -- (6.2)–(6.7), hand-computed ----------------------------------------------------------------

def test_left_turn_by_hand():
    # v = 0.1, ω = 0.2 → r = 0.5, C = [0, 0.5]; C_wheel = C − P:
    #   fl [−0.22, 0.32]  ml [0, 0.32]  rl [0.20, 0.32]  fr [−0.22, 0.68]  mr [0, 0.68]  rr [0.20, 0.68]
    # ω_wheel = ‖C_wheel‖·0.2/0.065, e.g. fl √(0.22² + 0.32²) = √0.1508 = 0.388330 → 1.194861 rad/s
    wheels, steer, turn = wheel_commands(0.1, 0.2, G)
    assert turn is TurnClass.LEFT
    np.testing.assert_allclose(wheels, [
        math.sqrt(0.1508) * 0.2 / 0.065,   # 1.194861
        0.32 * 0.2 / 0.065,                # 0.984615
        math.sqrt(0.1424) * 0.2 / 0.065,   # 0.20² + 0.32² = 0.1424 → 1.161105
        math.sqrt(0.5108) * 0.2 / 0.065,   # 0.22² + 0.68² = 0.5108 → 2.199085
        0.68 * 0.2 / 0.065,                # 2.092308
        math.sqrt(0.5024) * 0.2 / 0.065,   # 0.20² + 0.68² = 0.5024 → 2.180929
    ], rtol=1e-12)
    # α = β − π/2 with β = atan2(y, x): front wheels steer left, rear wheels right.
    np.testing.assert_allclose(steer, [
        math.atan(0.22 / 0.32),    # +34.5085°
        -math.atan(0.20 / 0.32),   # −32.0054°
        math.atan(0.22 / 0.68),    # +17.9279°
        -math.atan(0.20 / 0.68),   # −16.3895°
    ], rtol=1e-12)
    assert np.degrees(steer) == pytest.approx([34.5085, -32.0054, 17.9279, -16.3895], abs=1e-4)
    assert all(wheels[3:] > wheels[:3])  # the outer (right) side runs faster


def test_sharp_left_by_hand_overrides_omega_and_clamps():
    # v = 0.1, ω = 1 → r_cmd = 0.1 < 0.24: ω = 3·0.1/(2·0.36) = 0.416667, r = 0.1/0.416667 = 0.24.
    # C_wheel: fl [−0.22, 0.06]  ml [0, 0.06]  rl [0.20, 0.06]  fr [−0.22, 0.42]  mr [0, 0.42]  rr [0.20, 0.42]
    w = 0.3 / 0.72
    wheels, steer, turn = wheel_commands(0.1, 1.0, G)
    assert turn is TurnClass.SHARP_LEFT
    np.testing.assert_allclose(wheels, np.array([
        math.sqrt(0.0520),  # 0.22² + 0.06² = 0.0520 → 1.461763 rad/s
        0.06,               # 0.384615
        math.sqrt(0.0436),  # 0.20² + 0.06² = 0.0436 → 1.338501
        math.sqrt(0.2248),  # 0.22² + 0.42² = 0.2248 → 3.039300
        0.42,               # 2.692308
        math.sqrt(0.2164),  # 0.20² + 0.42² = 0.2164 → 2.981975
    ]) * w / 0.065, rtol=1e-12)
    # The inner wheels would need atan(0.22/0.06) = 74.74° and −atan(0.20/0.06) = −73.30°:
    # beyond ±60°, so clamped. The outer ones are within the limit.
    np.testing.assert_allclose(steer, [60 * DEG, -60 * DEG, math.atan(0.22 / 0.42), -math.atan(0.20 / 0.42)],
                               rtol=1e-12)
    assert np.degrees(steer[2:]) == pytest.approx([27.6460, -25.4633], abs=1e-4)


def test_in_place_by_hand():
    # v = 0, ω = 1 → r = 0, C = base_link, C_wheel = −P; |v_wheel| = ‖P‖:
    #   front √(0.22² + 0.18²) = √0.0808 = 0.284253 → 4.373129 rad/s
    #   middle 0.18 → 2.769231      rear √(0.20² + 0.18²) = √0.0724 = 0.269072 → 4.139577
    # Counter-clockwise: the left side drives backward, the right side forward.
    f, m, r = math.sqrt(0.0808) / R, 0.18 / R, math.sqrt(0.0724) / R
    wheels, steer, turn = wheel_commands(0.0, 1.0, G)
    assert turn is TurnClass.IN_PLACE
    np.testing.assert_allclose(wheels, [-f, -m, -r, f, m, r], rtol=1e-12)
    # Corner wheels tangent to the circle through them about base_link (a diamond, none clamped):
    # fl −atan(0.22/0.18) = −50.71°, rl +atan(0.20/0.18) = +48.01°, and mirrored on the right.
    a, b = math.atan(0.22 / 0.18), math.atan(0.20 / 0.18)
    np.testing.assert_allclose(steer, [-a, b, a, -b], rtol=1e-12)
    # Clockwise: same steering, every wheel reversed.
    wheels_cw, steer_cw, _ = wheel_commands(0.0, -1.0, G)
    np.testing.assert_allclose(wheels_cw, -wheels)
    np.testing.assert_allclose(steer_cw, steer)


@pytest.mark.parametrize("v", [0.1, -0.25, 0.0])
def test_no_turn_drives_every_wheel_at_v(v):
    wheels, steer, turn = wheel_commands(v, 0.0, G)
    assert turn is TurnClass.NONE
    np.testing.assert_allclose(wheels, np.full(6, v / 0.065))   # 0.1/0.065 = 1.538462 rad/s
    np.testing.assert_array_equal(steer, np.zeros(4))


def test_reversing_keeps_the_steering_and_reverses_the_wheels():
    for w in (0.2, 1.0, -0.2, -1.0):  # curved and sharp, both directions
        fwd, rev = wheel_commands(0.1, w, G), wheel_commands(-0.1, w, G)
        assert fwd[2] is rev[2]
        np.testing.assert_allclose(rev[0], -fwd[0])
        np.testing.assert_allclose(rev[1], fwd[1])


COMMANDS = [(v, w) for v in (0.3, 0.1, 0.0, -0.1) for w in (2.0, 0.6, 0.2, 0.01, 0.0, -0.01, -0.2, -0.6, -2.0)]


@pytest.mark.parametrize("v, w", COMMANDS)
def test_left_and_right_mirror(v, w):
    wheels, steer, turn = wheel_commands(v, w, G)
    m_wheels, m_steer, m_turn = wheel_commands(v, -w, G)
    assert m_turn.value == turn.value.replace("left", "?").replace("right", "left").replace("?", "right")
    np.testing.assert_allclose(m_wheels, wheels[MIRROR_WHEELS], atol=1e-12)
    np.testing.assert_allclose(m_steer, -steer[MIRROR_STEER], atol=1e-12)


@pytest.mark.parametrize("v, w", [c for c in COMMANDS if c[1] != 0])
def test_wheels_roll_as_one_rigid_body_about_the_turn_centre(v, w):
    """Each unclamped steered wheel points perpendicular to the line to the turn centre, and every
    wheel's velocity vector is the body's rotation about that centre. The body's yaw rate is ω,
    except when reversing: then the steering is kept (6.1) and the rover yaws at −ω, like a car."""
    turn, v_used, w_used = classify(v, w, G)
    wheels, steer, _ = wheel_commands(v, w, G)
    assert turn is not TurnClass.NONE
    centre = np.array([0.0, abs(v_used) / w_used])
    yaw_rate = w_used * (1.0 if v_used >= 0 else -1.0)
    heading = dict(zip(WHEELS, np.zeros(6)))
    heading.update(zip(STEERED, steer))
    clamped = 0
    for i, name in enumerate(WHEELS):
        p = G.wheel_positions()[name]
        if abs(heading[name]) >= G.max_steer - 1e-12:
            clamped += 1
            continue
        d = np.array([math.cos(heading[name]), math.sin(heading[name])])
        assert np.dot(d, centre - p) == pytest.approx(0.0, abs=1e-12), name
        rel = p - centre
        np.testing.assert_allclose(wheels[i] * R * d, yaw_rate * np.array([-rel[1], rel[0]]), atol=1e-12)
    assert clamped == (2 if turn in (TurnClass.SHARP_LEFT, TurnClass.SHARP_RIGHT) else 0)


def test_steering_never_exceeds_the_limit():
    for v, w in COMMANDS:
        steer = wheel_commands(v, w, G)[1]
        assert np.all(np.abs(steer) <= G.max_steer)
    narrow = RoverGeometry(max_steer=30 * DEG)  # a left turn r = 0.5 wants 34.5° at the front left
    np.testing.assert_allclose(wheel_commands(0.1, 0.2, narrow)[1][0], 30 * DEG)


# -- the plugin, as a real process over real Zenoh ---------------------------------------------

def test_controller_process_commands_republishes_and_stops_on_timeout(tmp_path, namespace, port):
    f = write_launch(tmp_path, f"""
        namespace: {namespace}
        bus: {{listen: [tcp/127.0.0.1:{port}]}}
        sigint_timeout_s: 3
        plugins:
          - name: controller
            plugin: sojourn.plugins.rover_controller:RoverController
            params: {{max_speed: 0.5, cmd_timeout_s: 0.5, rate_hz: 20}}
        """)
    proc = start("launch", str(f))
    session = None
    try:
        session = wait_for(lambda: _try_open(f"tcp/127.0.0.1:{port}"), timeout=15, what="the launcher's bus")
        got: list[tuple[float, DriveCommand]] = []
        lock = threading.Lock()

        def on_drive(sample):
            msg = codec.decode(sample.payload.to_bytes(), DriveCommand)
            with lock:
                got.append((time.monotonic(), msg))

        def since(t0):
            with lock:
                return [m for t, m in got if t >= t0]

        session.declare_subscriber(f"{namespace}/drive", on_drive)
        pub = session.declare_publisher(f"{namespace}/cmd_vel")
        wait_for(lambda: pub.matching_status.matching, timeout=15, what="the controller's cmd_vel input")

        # 1 m/s straight is faster than max_speed: every wheel at 0.5/0.065 = 7.692308 rad/s.
        fast = codec.encode(TwistStamped(twist=Twist(linear=Vector3(x=1.0))))   # unstamped: stamped on receipt
        t0 = time.monotonic()
        pub.put(fast)
        first = wait_for(lambda: since(t0), timeout=5, what="a drive command")[0]
        np.testing.assert_allclose(first.wheel_velocity, np.full(6, 0.5 / 0.065))
        np.testing.assert_array_equal(first.steering_angle, np.zeros(4))
        assert abs(first.header.stamp - time.time_ns()) < 5e9  # stamped on the run's (wall) clock

        # One left-turn command (v = 0.1, ω = 0.2; see test_left_turn_by_hand), then silence.
        t1 = time.monotonic()
        left_stamp = time.time_ns() - 123_456_789
        pub.put(codec.encode(TwistStamped(header=Header(stamp=left_stamp),
                                          twist=Twist(linear=Vector3(x=0.1), angular=Vector3(z=0.2)))))
        stop = wait_for(lambda: [m for m in since(t1) if not m.wheel_velocity.any()], timeout=5,
                        what="the watchdog's stop")[0]
        t_stop = time.monotonic()
        turning = [m for m in since(t1) if m.wheel_velocity.any()]
        expected_wheels, expected_steer, _ = wheel_commands(0.1, 0.2, G)
        np.testing.assert_allclose(turning[-1].wheel_velocity, expected_wheels)
        np.testing.assert_allclose(turning[-1].steering_angle, expected_steer)
        assert turning[-1].wheel_velocity[0] == pytest.approx(1.194861, abs=1e-6)
        assert len(turning) >= 5, "republished at rate_hz while the command was fresh"  # ~10 in 0.5 s
        # The command's stamp travels on, repeats included: a simulator in lockstep waits for it.
        assert {m.header.stamp for m in turning} == {left_stamp}
        assert stop.header.stamp > left_stamp
        assert t_stop - t1 >= 0.4, "stopped before cmd_timeout_s"
        # The stop zeroes the wheels and keeps the steering; it is repeated at rate_hz.
        np.testing.assert_allclose(stop.steering_angle, expected_steer)
        time.sleep(0.5)
        after = since(t1)[len(turning):]
        assert len(after) >= 5 and not any(m.wheel_velocity.any() for m in after)
    finally:
        if session is not None:
            session.close()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out
    assert "wheels stopped" in out


def _try_open(endpoint):
    try:
        return bus.open_peer(endpoint)
    except bus.BusError:
        return None
