"""Following a plan: Nav2's controller role, ``compute_velocity_commands(pose, velocity, plan)``, as a
plain object the navigator calls at every command time (pure functions of their inputs: no bus).

``PursuitController`` is pure pursuit (Coulter 1992) on the plan's polyline, with what this rover
needs on top: it turns on the spot when the plan points more than ``in_place_angle`` away (Table
6.1's IN_PLACE, which the rover does and a car cannot), it slows on arcs tighter than a radius
(the steering and the capped turn rate must keep up, or the arc is swung wide into the rocks the
plan avoids; Macenski et al. 2023, "Regulated pure pursuit for robot path tracking"), for the
hazard cost under its lookahead when a rock is close, and on the approach to the goal, and it
limits accelerations, so a replan or a jump of the estimate never makes it lurch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sojourn.plugins.path_follower.pursuit import Track


@dataclass(frozen=True)
class Command:
    v: float
    omega: float
    progress: float          # arc length reached along the plan, m
    remaining: float         # arc length left, m
    at_goal: bool            # within the goal tolerance of the plan's end
    turning_in_place: bool


class Controller(Protocol):
    def compute_velocity_commands(self, pose: tuple[float, float, float], velocity: tuple[float, float],
                                  dt: float, cost_ahead: float = 0.0) -> Command: ...

    def set_plan(self, plan: np.ndarray) -> None: ...


class PursuitConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    speed: float = Field(0.2, gt=0, description="cruise speed on free ground, m/s")
    min_speed: float = Field(0.04, gt=0, description="the slowest it creeps while driving (not turning on the spot)")
    max_turn_rate: float = Field(0.5, gt=0, description="|ω| limit, rad/s, driving and on the spot")
    lookahead_m: float = Field(0.6, gt=0, description="pure pursuit's lookahead along the plan, m")
    in_place_angle: float = Field(0.8, gt=0, le=math.pi, description="turn on the spot when the lookahead point "
                                  "is further off the heading than this, rad (and resume below half of it)")
    min_radius_m: float = Field(0.9, gt=0, description="on arcs tighter than this radius the speed drops in "
                                "proportion (v × R / this), so the steering keeps up; wider arcs are driven "
                                "at full speed (Macenski et al. 2023's regulated pure pursuit, its default)")
    hazard_free_cost: float = Field(0.25, ge=0, lt=1, description="hazard costs (0–1 of the traversable range) "
                                    "up to this do not slow the rover: with the hazard map's default decay "
                                    "0.25 is ~0.35 m of clearance beyond the footprint, four stopping "
                                    "distances at 0.25 m/s")
    hazard_slowdown: float = Field(0.6, ge=0, le=1, description="from hazard_free_cost up to the highest "
                                   "traversable cost under the lookahead, the speed drops linearly by up to "
                                   "this fraction")
    approach_m: float = Field(0.8, gt=0, description="within this of the goal the speed ramps down")
    goal_tolerance_m: float = Field(0.25, gt=0, description="the goal counts as reached within this, m")
    max_accel: float = Field(0.4, gt=0, description="m/s² either way")
    max_angular_accel: float = Field(1.5, gt=0, description="rad/s² either way")


def _over(value: float, floor: float) -> float:
    """Where ``value`` (0–1) lies between ``floor`` and 1, clipped to 0–1."""
    return min(max((value - floor) / (1.0 - floor), 0.0), 1.0)


class PursuitController:
    """Pure pursuit with turning on the spot, speed scaling and acceleration limits."""

    def __init__(self, cfg: PursuitConfig):
        self.cfg = cfg
        self.track: Track | None = None
        self.progress = 0.0
        self.window: float | None = None      # a one-off search window along the plan (relocate)
        self.turning = False

    def set_plan(self, plan: np.ndarray) -> None:
        """A new plan (M × 2): progress restarts where the rover projects onto it, which a replan
        from the rover's own pose makes its start."""
        self.track = Track(plan) if len(plan) >= 2 else None
        self.progress = 0.0

    def relocate(self) -> None:
        """The estimate jumped (a loop closure): look for the rover along the whole plan again,
        not only just ahead of where it was."""
        self.progress = 0.0
        self.window = None if self.track is None else self.track.length

    def compute_velocity_commands(self, pose, velocity, dt: float, cost_ahead: float = 0.0) -> Command:
        c, track = self.cfg, self.track
        x, y, yaw = pose
        if track is None:
            return self._limited(0.0, 0.0, velocity, dt, 0.0, 0.0, False, False)
        window, self.window = self.window or max(2.0 * c.lookahead_m, 1.0), None
        s, _ = track.project((x, y), self.progress, self.progress + window)
        self.progress = max(s, self.progress)
        remaining = track.length - self.progress
        end = track.points[-1]
        to_end = math.hypot(end[0] - x, end[1] - y)
        if to_end <= c.goal_tolerance_m:
            return self._limited(0.0, 0.0, velocity, dt, self.progress, remaining, True, False)
        target = track.point_at(self.progress + c.lookahead_m)
        dx, dy = target[0] - x, target[1] - y
        xr, yr = math.cos(yaw) * dx + math.sin(yaw) * dy, -math.sin(yaw) * dx + math.cos(yaw) * dy
        bearing = math.atan2(yr, xr)
        # Hysteresis: start turning on the spot beyond in_place_angle, drive again below half of it.
        self.turning = abs(bearing) > (c.in_place_angle / 2 if self.turning else c.in_place_angle)
        if self.turning:
            w = math.copysign(min(c.max_turn_rate, max(0.15, 1.5 * abs(bearing))), bearing)
            return self._limited(0.0, w, velocity, dt, self.progress, remaining, False, True)
        dist2 = max(xr * xr + yr * yr, 1e-9)
        kappa = 2.0 * yr / dist2
        v = c.speed * min(1.0, 1.0 / (max(abs(kappa), 1e-9) * c.min_radius_m))
        v *= 1.0 - c.hazard_slowdown * _over(cost_ahead, c.hazard_free_cost)
        v = min(v, c.speed * max(to_end / c.approach_m, 0.0) + c.min_speed)
        v = max(v, c.min_speed)
        w = kappa * v
        if abs(w) > c.max_turn_rate:      # keep the arc: slow down rather than swing wide
            v *= c.max_turn_rate / abs(w)
            w = math.copysign(c.max_turn_rate, w)
        return self._limited(v, w, velocity, dt, self.progress, remaining, False, False)

    def _limited(self, v, w, velocity, dt, progress, remaining, at_goal, turning) -> Command:
        v0, w0 = velocity
        dv, dw = self.cfg.max_accel * dt, self.cfg.max_angular_accel * dt
        v = float(np.clip(v, v0 - dv, v0 + dv))
        w = float(np.clip(w, w0 - dw, w0 + dw))
        return Command(v, w, progress, remaining, at_goal, turning)
