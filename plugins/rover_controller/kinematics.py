"""The rover's steering kinematics, thesis §6.2: a (v, ω) command becomes six wheel velocities and
four steering angles. Pure functions, no bus.

Conventions (those of ``sojourn.plugins.sojourner``): base_link at the centre of the middle
axle, x forward, y left; a positive wheel velocity drives forward, a positive steering angle
turns the wheel to the left.

Boundary decisions the thesis leaves open (Table 6.1 uses open intervals):

* r_cmd exactly ±2·l3/3 is a LEFT / RIGHT turn. The sharp-turn override gives the same ω there
  (3|v|/(2·l3) = |v|/r_cmd), so the choice only names the class; the command is continuous.
* ω = 0 is NONE whatever v is (straight, ω = 0); v = 0 and ω = 0 is NONE with zero velocities.
* v = 0 and ω ≠ 0 is IN_PLACE (r_cmd = 0).
* A radius too large for a float (|v|/ω overflows, ω subnormal) is driving straight: NONE.
* Reversing: r_cmd = |v|/ω (6.1) keeps the turn centre on the side ω names, so the wheels steer
  as they would driving forward and only the wheel velocities change sign, like a car backing
  up. The body then yaws at −ω: a reversing command does not realise its Twist's angular.z.
"""

from __future__ import annotations

import math
from enum import Enum

import numpy as np

from sojourn.plugins.sojourner import STEERED, WHEELS, RoverGeometry

_STEERED_INDEX = [WHEELS.index(w) for w in STEERED]
_LEFT_SIDE = np.array([w.endswith("_left") for w in WHEELS])


class TurnClass(Enum):
    """The turn classes of Table 6.1 (Figure 6.5)."""

    LEFT = "left"
    SHARP_LEFT = "sharp_left"
    RIGHT = "right"
    SHARP_RIGHT = "sharp_right"
    IN_PLACE = "in_place"
    NONE = "none"


def min_turn_radius(geometry: RoverGeometry) -> float:
    """2·l3/3, Table 6.1's sharpest curved turn: it keeps the turn centre l3/6 outside the inner
    wheels, so every wheel has the centre on the same side and one α rule serves both sides."""
    return 2.0 * geometry.l3 / 3.0


def classify(v_cmd: float, w_cmd: float, geometry: RoverGeometry) -> tuple[TurnClass, float, float]:
    """Table 6.1: the turn class of a command and the (v, ω) to execute."""
    if not (math.isfinite(v_cmd) and math.isfinite(w_cmd)):
        raise ValueError(f"non-finite command v={v_cmd}, ω={w_cmd}")
    if w_cmd == 0.0:
        return TurnClass.NONE, float(v_cmd), 0.0
    if v_cmd == 0.0:
        return TurnClass.IN_PLACE, 0.0, float(w_cmd)
    r_cmd = abs(v_cmd) / w_cmd  # (6.1)
    if math.isinf(r_cmd):
        return TurnClass.NONE, float(v_cmd), 0.0
    r_min = min_turn_radius(geometry)
    # Sharp turns keep v and lower ω so the radius is r_min: ω = ±3|v|/(2·l3).
    if r_cmd >= r_min:
        return TurnClass.LEFT, float(v_cmd), float(w_cmd)
    if r_cmd > 0:
        return TurnClass.SHARP_LEFT, float(v_cmd), abs(v_cmd) / r_min
    if r_cmd <= -r_min:
        return TurnClass.RIGHT, float(v_cmd), float(w_cmd)
    return TurnClass.SHARP_RIGHT, float(v_cmd), -abs(v_cmd) / r_min


def wheel_commands(v_cmd: float, w_cmd: float,
                   geometry: RoverGeometry) -> tuple[np.ndarray, np.ndarray, TurnClass]:
    """(6.2)–(6.7): wheel angular velocities (6,) in rad/s in WHEELS order, steering angles (4,)
    in rad in STEERED order (wrapped to (−π, π], clamped to ±max_steer), and the turn class."""
    turn, v, w = classify(v_cmd, w_cmd, geometry)
    if turn is TurnClass.NONE:
        return np.full(6, v / geometry.wheel_radius), np.zeros(4), turn

    r = abs(v) / w                                           # (6.2); 0 for an in-place turn
    centre = np.array([0.0, r])                              # (6.3)
    positions = np.array([geometry.wheel_positions()[name] for name in WHEELS])  # Table 6.2
    c_wheel = centre - positions                             # (6.4)
    speed = np.hypot(c_wheel[:, 0], c_wheel[:, 1]) * abs(w)  # (6.5)
    if turn is TurnClass.IN_PLACE:
        # ω > 0 (counter-clockwise): the right side drives forward, the left side backward.
        sign = np.where(_LEFT_SIDE, -np.sign(w), np.sign(w))
    else:
        sign = np.sign(v)
    wheel_velocity = sign * speed / geometry.wheel_radius    # (6.6)

    beta = np.arctan2(c_wheel[:, 1], c_wheel[:, 0])          # (6.7)
    # α turns the wheel's axle onto the line to the centre: β ∓ π/2 picks, of the two headings
    # perpendicular to it, the one within ±π/2 (forward-facing), given which side the centre is.
    if turn in (TurnClass.LEFT, TurnClass.SHARP_LEFT):
        alpha = beta - np.pi / 2
    elif turn in (TurnClass.RIGHT, TurnClass.SHARP_RIGHT):
        alpha = beta + np.pi / 2
    else:  # in place: the centre, base_link, is right of the left wheels and left of the right ones
        alpha = np.where(_LEFT_SIDE, beta + np.pi / 2, beta - np.pi / 2)
    alpha = np.pi - np.mod(np.pi - alpha, 2 * np.pi)         # wrap to (−π, π]
    steering = np.clip(alpha[_STEERED_INDEX], -geometry.max_steer, geometry.max_steer)
    return wheel_velocity, steering, turn
