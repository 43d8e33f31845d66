"""Keyboard teleop: the key → command mapping as pure functions, the refusal to run without a
terminal, and the real plugin process driven through a pseudo-terminal."""

from __future__ import annotations

import os
import subprocess

import pytest

from conftest import Collector, ENV, SOJOURN, alive_nodes, wait_for
from sojourn.plugins.teleop import Drive, apply_key, parse_keys, twist_for
from sojourn.schemas import TwistStamped

STEPS = dict(speed_step=0.01, turn_step=0.01, max_speed=0.05, max_turn_rate=0.03)


def press(keys: str, state: Drive = Drive()) -> Drive:
    for k in parse_keys(keys):
        state = apply_key(state, k, **STEPS)
    return state


def test_parse_keys_arrows_wasd_and_others():
    assert parse_keys("\x1b[A\x1b[B\x1b[C\x1b[D") == ["up", "down", "right", "left"]
    assert parse_keys("\x1bOA") == ["up"]                     # application cursor mode
    assert parse_keys("wasdWASD xq") == ["up", "left", "down", "right"] * 2 + ["stop", "stop", "quit"]
    assert parse_keys("z1\x1b[5~w\x1b[1;5Cs") == ["up", "down"]   # unknown keys and sequences skipped


def test_apply_key_steps_clamps_and_snaps():
    assert press("w") == Drive(0.01, 0.0)
    assert press("www").v == pytest.approx(0.03)
    assert press("w" * 20).v == pytest.approx(0.05)          # clamped at max_speed
    assert press("s" * 20).v == pytest.approx(-0.05)
    assert press("w" * 20 + "s" * 5) == Drive(0.0, 0.0)       # exactly back to zero, no float drift
    assert press("aa").yaw_rate == pytest.approx(0.02)
    assert press("d" * 9).yaw_rate == pytest.approx(-0.03)
    assert press("wwaa ") == Drive(0.0, 0.0)                  # space stops both
    assert press("wwaaq") == Drive(0.0, 0.0, True)            # quit stops too
    assert apply_key(Drive(0.02, 0.01), "nothing", **STEPS) == Drive(0.02, 0.01)


def test_twist_for_keeps_left_meaning_left_when_reversing():
    fwd = twist_for(Drive(0.02, 0.01))
    assert (fwd.linear.x, fwd.angular.z) == (0.02, 0.01)
    back = twist_for(Drive(-0.02, 0.01))                        # the controller yaws opposite to ω for v < 0
    assert (back.linear.x, back.angular.z) == (-0.02, -0.01)
    spin = twist_for(Drive(0.0, 0.01))
    assert (spin.linear.x, spin.angular.z) == (0.0, 0.01)


def test_without_a_terminal_it_explains_and_exits_non_zero(router, namespace):
    proc = subprocess.run([*SOJOURN, "run", "sojourn.plugins.teleop:Teleop", "--name", "teleop",
                           "--connect", router[1], "-n", namespace], env=ENV, stdin=subprocess.DEVNULL,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=30)
    assert proc.returncode == 2, proc.stdout
    assert "needs a terminal" in proc.stdout and "sojourn run teleop" in proc.stdout


def test_keys_through_a_pty_drive_cmd_vel(router, namespace):
    session, endpoint = router
    cmds = Collector(session, f"{namespace}/cmd_vel", TwistStamped)
    master, slave = os.openpty()
    proc = subprocess.Popen([*SOJOURN, "run", "sojourn.plugins.teleop:Teleop", "--name", "teleop",
                             "--connect", endpoint, "-n", namespace, "-p", "rate_hz=20"],
                            env=ENV, stdin=slave, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    os.close(slave)
    try:
        wait_for(lambda: "teleop" in alive_nodes(session, namespace), timeout=15, what="teleop up")

        def latest() -> tuple[float, float]:
            with cmds.lock:
                t = cmds.items[-1] if cmds.items else None
            return (round(t.twist.linear.x, 6), round(t.twist.angular.z, 6)) if t else (None, None)

        wait_for(lambda: latest() == (0.0, 0.0), timeout=5, what="zero cmd_vel before any key")
        os.write(master, b"ww")
        wait_for(lambda: latest() == (0.02, 0.0), timeout=5, what="v 0.02 after w w")
        os.write(master, b"\x1b[D")                                    # ← : turn left
        wait_for(lambda: latest() == (0.02, 0.01), timeout=5, what="ω 0.01 after ←")
        os.write(master, b"\x1b[B\x1b[B\x1b[B")                        # ↓ ×3: reversing at 0.01
        wait_for(lambda: latest() == (-0.01, -0.01), timeout=5, what="reverse, ω negated")
        os.write(master, b" ")
        wait_for(lambda: latest() == (0.0, 0.0), timeout=5, what="stop after space")
        os.write(master, b"wq")
        assert proc.wait(timeout=10) == 0
        assert latest() == (0.0, 0.0)                                  # the last word is a stop
    finally:
        if proc.poll() is None:
            proc.kill()
        out = proc.communicate(timeout=10)[0]
        os.close(master)
    assert "v +0.020 m/s" in out, out
