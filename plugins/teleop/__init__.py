"""Keyboard teleoperation: drive the rover from a terminal.

    sojourn launch launch/drive.yaml                      # terminal 1: the sim, controller, ...
    sojourn run teleop -n rover                           # terminal 2: this, with the keyboard
    #   (before the entry point is installed: sojourn run sojourn.plugins.teleop:Teleop -n rover)

Keys: ↑/w faster, ↓/s slower (below zero: reverse), ←/a turn left, →/d turn right, space/x stop,
q quit. The speed and turn rate change in steps (``speed_step``, ``turn_step``) within ±``max_speed``
and ±``max_turn_rate``; the command is republished on ``cmd_vel`` at ``rate_hz`` whether or not a key
was pressed (the controller stops the wheels when cmd_vel goes quiet).

"Left" always means the rover's nose turns left (anticlockwise): the rover controller yaws the
rover opposite to ω when v < 0, so when reversing the published ω is negated.

It reads raw keys from its standard input, which must be a terminal: a plugin started by a launch
file has none, so this one logs an error and exits with status 2 there. Run it with ``sojourn run``
in a terminal of its own.
"""

from __future__ import annotations

import os
import select
import sys
from dataclasses import dataclass

from pydantic import BaseModel, Field

from sojourn.core.plugin import Output, Plugin
from sojourn.schemas import Header, Twist, TwistStamped, Vector3

__all__ = ["Drive", "Teleop", "apply_key", "parse_keys", "twist_for"]

_ESCAPES = {"\x1b[A": "up", "\x1b[B": "down", "\x1b[C": "right", "\x1b[D": "left",
            "\x1bOA": "up", "\x1bOB": "down", "\x1bOC": "right", "\x1bOD": "left"}
_LETTERS = {"w": "up", "s": "down", "a": "left", "d": "right", " ": "stop", "x": "stop", "q": "quit",
            "\x03": "quit", "\x04": "quit"}   # also Ctrl-C and Ctrl-D, should they arrive as bytes


@dataclass(frozen=True)
class Drive:
    """The commanded speed (m/s, + forward) and yaw rate (rad/s, + anticlockwise)."""

    v: float = 0.0
    yaw_rate: float = 0.0
    quit: bool = False


def parse_keys(data: str) -> list[str]:
    """Key names (up, down, left, right, stop, quit) in typed text; other keys are skipped."""
    keys, i = [], 0
    while i < len(data):
        seq = data[i:i + 3]
        if seq in _ESCAPES:
            keys.append(_ESCAPES[seq])
            i += 3
            continue
        if data[i] == "\x1b":            # another escape sequence: skip it whole
            i += 1
            if i < len(data) and data[i] in "[O":
                i += 1
                while i < len(data) and not data[i].isalpha() and data[i] != "~":
                    i += 1
                i += 1
            continue
        name = _LETTERS.get(data[i].lower())
        if name:
            keys.append(name)
        i += 1
    return keys


def _clip(x: float, limit: float) -> float:
    return max(-limit, min(limit, x))


def apply_key(state: Drive, key: str, *, speed_step: float, turn_step: float, max_speed: float,
              max_turn_rate: float) -> Drive:
    """The drive after one key; values snap to whole steps so that repeated presses return to 0."""
    v, w = state.v, state.yaw_rate
    if key == "up":
        v += speed_step
    elif key == "down":
        v -= speed_step
    elif key == "left":
        w += turn_step
    elif key == "right":
        w -= turn_step
    elif key == "stop":
        v = w = 0.0
    elif key == "quit":
        return Drive(0.0, 0.0, True)
    else:
        return state
    v = round(_clip(v, max_speed) / speed_step) * speed_step
    w = round(_clip(w, max_turn_rate) / turn_step) * turn_step
    return Drive(_clip(v, max_speed) + 0.0, _clip(w, max_turn_rate) + 0.0, False)   # + 0.0: no -0.0


def twist_for(state: Drive) -> Twist:
    """The cmd_vel for a drive: ω is negated when reversing (the controller yaws opposite to ω there)."""
    omega = -state.yaw_rate if state.v < 0 else state.yaw_rate
    return Twist(linear=Vector3(x=state.v), angular=Vector3(z=omega + 0.0))


class Teleop(Plugin):
    """Drive from the keyboard (arrows/WASD, space stops, q quits) in a terminal: publishes cmd_vel."""

    class Params(BaseModel):
        speed_step: float = Field(0.01, gt=0, description="m/s per ↑/↓ press")
        turn_step: float = Field(0.01, gt=0, description="rad/s per ←/→ press")
        max_speed: float = Field(0.1, gt=0, description="|v| limit, m/s")
        max_turn_rate: float = Field(0.1, gt=0, description="|yaw rate| limit, rad/s")
        rate_hz: float = Field(10.0, gt=0, description="cmd_vel rate")
        poll_hz: float = Field(50.0, gt=0, description="how often the keyboard is read")
        stop_repeats: int = Field(3, ge=1, description="zero Twists sent on quit")
        frame: str = Field("base_link", description="frame_id of the commands")

    outputs = {"cmd_vel": Output(TwistStamped)}

    def on_start(self) -> None:
        self._saved = None
        self.fd = sys.stdin.fileno() if sys.stdin is not None else -1
        if self.fd < 0 or not os.isatty(self.fd):
            self.log.error("teleop reads the keyboard and needs a terminal on stdin; it has none (a launch "
                           "file gives plugins none). Run it in a terminal of its own: sojourn run teleop")
            raise SystemExit(2)
        import termios
        import tty
        self._saved = termios.tcgetattr(self.fd)
        tty.setcbreak(self.fd)            # keys one by one, no echo; Ctrl-C still signals
        self.state = Drive()
        self.quitting = 0
        sys.stderr.write("teleop: ↑/w ↓/s speed, ←/a →/d turn, space stop, q quit\r\n")
        sys.stderr.flush()
        self.every(1.0 / self.params.poll_hz, self.poll)
        self.every(1.0 / self.params.rate_hz, self.send)

    def on_stop(self) -> None:
        if self._saved is not None:
            import termios
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None

    def poll(self) -> None:
        if self.state.quit:
            return
        data = b""
        while select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, 64)
            if not chunk:                  # end of input: treat as quit
                data += b"q"
                break
            data += chunk
        if not data:
            return
        p = self.params
        before = self.state
        for key in parse_keys(data.decode("utf-8", "replace")):
            self.state = apply_key(self.state, key, speed_step=p.speed_step, turn_step=p.turn_step,
                                   max_speed=p.max_speed, max_turn_rate=p.max_turn_rate)
            if self.state.quit:
                break
        if self.state != before:
            self.log.info("v %+.3f m/s, yaw rate %+.3f rad/s%s", self.state.v, self.state.yaw_rate,
                          " (quit)" if self.state.quit else "")
            self.send()

    def send(self) -> None:
        self.publish("cmd_vel", TwistStamped(header=Header(stamp=self.now(), frame_id=self.params.frame),
                                             twist=twist_for(self.state)))
        if self.state.quit:
            self.quitting += 1
            if self.quitting >= self.params.stop_repeats:
                self._rt.request_stop()
