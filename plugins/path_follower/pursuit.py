"""Pure pursuit on a waypoint path, as pure functions (no bus, no clock), for the path follower.

    path = Track(points)                                   # (N, 2) waypoints, world frame
    cmd = pursue(path, x, y, yaw, progress, lookahead=1.0, speed=0.05, max_turn_rate=0.05)
    cmd.v, cmd.omega                                       # the Twist to send
    progress = cmd.progress                                # arc length reached; never decreases
    cmd.done                                               # at the end of the path: send zero

Progress is tracked along the path: each call projects the pose onto the path only within a
window ahead of the last progress (``window`` metres), so a path that crosses itself (the
figure-eight's crossing) is never confused with its other branch, and a pose far behind or off
the path never makes the follower jump backwards. The lookahead point is ``lookahead`` metres of
arc beyond the projection. Pure pursuit's curvature κ = 2·sin(α)/L (α the bearing of the
lookahead point in the robot frame, L its distance) gives ω = κ·v, clipped to ±max_turn_rate: a
curve tighter than v/max_turn_rate cannot be followed exactly, the rover swings wide and the
pursuit brings it back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class Track:
    """A polyline with its cumulative arc length; consecutive duplicate points are dropped."""

    def __init__(self, points) -> None:
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
            raise ValueError(f"a track needs at least two (x, y) waypoints, got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError("a track's waypoints must be finite")
        keep = np.r_[True, np.hypot(*np.diff(p, axis=0).T) > 1e-9]
        self.points = p[keep]
        if len(self.points) < 2:
            raise ValueError("a track needs at least two distinct waypoints")
        seg = np.diff(self.points, axis=0)
        self.seg_len = np.hypot(*seg.T)
        self.s = np.concatenate([[0.0], np.cumsum(self.seg_len)])   # arc length at each waypoint
        self.length = float(self.s[-1])

    def point_at(self, s: float) -> np.ndarray:
        """The point at arc length ``s`` (clamped to the ends)."""
        s = min(max(s, 0.0), self.length)
        i = int(np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.seg_len) - 1))
        t = (s - self.s[i]) / self.seg_len[i]
        return self.points[i] + t * (self.points[i + 1] - self.points[i])

    def project(self, xy, s_from: float, s_to: float) -> tuple[float, float]:
        """Arc length of the path point nearest ``xy`` among those with s in [s_from, s_to], and
        its distance."""
        s_from, s_to = max(0.0, s_from), min(self.length, s_to)
        q = np.asarray(xy, dtype=np.float64)
        i0 = int(np.clip(np.searchsorted(self.s, s_from, side="right") - 1, 0, len(self.seg_len) - 1))
        i1 = int(np.clip(np.searchsorted(self.s, s_to, side="left"), i0 + 1, len(self.s) - 1))
        a, b = self.points[i0:i1], self.points[i0 + 1:i1 + 1]
        ab = b - a
        t = np.clip(((q - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
        s = self.s[i0:i1] + t * self.seg_len[i0:i1]
        s = np.clip(s, s_from, s_to)    # the window's ends cut the first and last segments
        d = np.array([np.hypot(*(self.point_at(v) - q)) for v in s])
        k = int(np.argmin(d))
        return float(s[k]), float(d[k])

    def repeated(self, laps: int) -> "Track":
        """The track driven ``laps`` times; it must be closed (its ends within 1 cm)."""
        if laps == 1:
            return self
        if np.hypot(*(self.points[0] - self.points[-1])) > 0.01:
            raise ValueError("laps > 1 needs a closed track (first and last waypoints equal)")
        return Track(np.vstack([self.points] + [self.points[1:]] * (laps - 1)))


@dataclass(frozen=True)
class Command:
    v: float
    omega: float
    progress: float            # arc length reached along the path, m
    done: bool                 # the end is reached: send zero
    target: tuple[float, float]
    cross_track: float         # distance from the path, m


def pursuit_omega(x: float, y: float, yaw: float, target, speed: float, max_turn_rate: float) -> float:
    """ω = κ·v by pure pursuit towards ``target``, clipped to ±max_turn_rate."""
    dx, dy = target[0] - x, target[1] - y
    c, s = math.cos(yaw), math.sin(yaw)
    xr, yr = c * dx + s * dy, -s * dx + c * dy          # the target in the robot frame
    dist2 = xr * xr + yr * yr
    if dist2 < 1e-12:
        return 0.0
    kappa = 2.0 * yr / dist2                             # = 2·sin(α)/L
    if xr < 0:                                           # behind: turn as hard as allowed towards it
        kappa = math.copysign(max(abs(kappa), 1e9), yr if yr != 0 else 1.0)
    return float(np.clip(kappa * speed, -max_turn_rate, max_turn_rate))


def pursue(track: Track, x: float, y: float, yaw: float, progress: float, *, lookahead: float, speed: float,
           max_turn_rate: float, goal_tolerance: float = 0.2, window: float | None = None) -> Command:
    """One control step: the command for a robot at (x, y, yaw) that has reached ``progress``."""
    window = max(2.0 * lookahead, 1.0) if window is None else window
    s, d = track.project((x, y), progress, progress + window)
    s = max(s, progress)                                 # never backwards
    end = track.points[-1]
    to_end = math.hypot(end[0] - x, end[1] - y)
    remaining = track.length - s
    if (to_end <= goal_tolerance and remaining <= lookahead + goal_tolerance) or remaining <= 1e-9:
        return Command(0.0, 0.0, track.length, True, (float(end[0]), float(end[1])), d)
    target = track.point_at(s + lookahead)
    omega = pursuit_omega(x, y, yaw, target, speed, max_turn_rate)
    return Command(speed, omega, s, False, (float(target[0]), float(target[1])), d)
