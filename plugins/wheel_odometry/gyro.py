"""Heading from a gyro: the IMU's angular rates integrated about the local vertical, for the wheel
odometry to use instead of the wheels' difference.

Why: a six-wheel rover turning on the spot scrubs its wheels, so the middle wheels' difference
misses part of every turn (8° of a 123° turn on flat ground here, before any slip) and the heading
error then grows the position error with every metre driven. Rovers have long taken the heading
from a gyro and the distance from the wheels (Sojourner's rate gyro, MER's IMU: Matthies et al. 1995;
Maimone et al. 2007).

* Vertical: the up direction in the body frame is turned by the gyro at every sample and pulled
  towards the accelerometer's specific force (a complementary filter, ``up_time_constant_s``), so
  roll φ and pitch θ; the accelerometer alone, low-passed, lags a turn on a slope (roll and pitch
  trade as the rover turns, and the low-passed vertical trails them: replaying nav_sparse's
  recorded IMU, the turns on the crater's 32° wall lost 6.5° that way and lose 0.5° now). The
  heading rate is the ZYX Euler yaw rate ψ̇ = (ω_y sin φ + ω_z cos φ) / cos θ, the yaw that a planar
  odometry carries. The accelerometer is trusted slowly (10 s): it sees the rover's bumps as well
  as gravity, and with 1 s the filter's vertical shook by up to 3° over rocks and slopes; on the
  navigation benchmark's sparse drive (2026-12-22) one turn on the spot on the crater's rim, roll
  and pitch swinging by up to 20° within a second, cost the heading 0.55°, and the prior's
  position 0.14 m across the track by the next goal (replaying the three drives' IMU: the
  vertical's error at the 99th percentile 1.4–1.7° → 0.36–0.38°, that turn's heading loss
  0.55° → 0.01°). (The rate about
  the vertical, ω · up, is the same while roll and pitch hold, but a turn on the spot on a slope
  turns about the slope's normal, roll and pitch trading as it goes, and ω · up gives cos(tilt) of
  it: 153° of 180° on a 32° slope; 28° lost in one turn on the crater's wall in the navigation
  benchmark.)
* Bias: learnt while the rover stands still (the caller says when: its wheels did not move), as
  the posterior mean of the rate under a prior N(0, bias_sigma²) — a short stop barely moves it, a
  long one measures it to noise_density / √T. While still, the odometry's heading does not change
  at all (a zero-rate update), so parking adds no drift.
* Samples are mean rates over the interval since the previous sample (what a strapdown IMU's delta
  angles give, and what the simulator publishes); the cumulative heading is kept per sample stamp
  and interpolated linearly at the joint states' stamps.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

_DEG_PER_H = math.pi / 180 / 3600


class GyroConfig(BaseModel):
    """What the odometry knows of its gyro (its data sheet), and how it uses it."""

    model_config = ConfigDict(extra="forbid")
    noise_density: float = Field(0.07 * math.pi / 180 / 60, ge=0,
                                 description="angle random walk, rad/√s: the heading's variance per second")
    bias_sigma: float = Field(1.0 * _DEG_PER_H, ge=0, description="σ of the unknown turn-on bias, rad/s")
    bias_window_s: float = Field(600.0, gt=0, description="still time the bias estimate remembers (the bias "
                                                          "wanders), s")
    up_time_constant_s: float = Field(10.0, gt=0, description="how fast the accelerometer pulls the vertical (turned "
                                      "by the gyro between samples) towards its own, s: long, since the gyro turns "
                                      "it all but exactly (a 1°/h bias tilts it by 0.003° over 10 s) while the rover's "
                                      "bumps and swings on rough ground shake the accelerometer by up to 0.9 g "
                                      "(module docstring)")
    history_s: float = Field(5.0, gt=0, description="IMU samples kept for interpolation, s")
    still_max_rate: float = Field(math.radians(0.2), gt=0, description="rad/s about the vertical: a rover whose "
                                  "wheels are stopped but whose gyro turns faster than this is sliding (on a "
                                  "slope), not still: its turn counts and its rate is not taken for the bias")


class GyroHeading:
    """Integrates IMU samples (:meth:`add`) into a heading about the vertical; :meth:`change`
    gives the heading turned between two stamps once the samples cover them."""

    def __init__(self, config: GyroConfig | None = None):
        self.config = config or GyroConfig()
        self.up = np.array([0.0, 0.0, 1.0])
        self.bias = np.zeros(3)
        self._still_sum = np.zeros(3)     # raw rate integrated over the still intervals, rad
        self._still_s = 0.0
        self._moving_s = 0.0              # since the last still interval: the bias error's lever arm
        # (stamp ns, heading rad, raw rate integral (3,) rad): cumulative since the first sample
        self._history: deque[tuple[int, float, np.ndarray]] = deque()

    @property
    def latest(self) -> int | None:
        return self._history[-1][0] if self._history else None

    @property
    def heading(self) -> float:
        """The heading integrated since the first sample, at the latest one (rad; 0 before any)."""
        return self._history[-1][1] if self._history else 0.0

    def add(self, stamp_ns: int, rate: np.ndarray, force: np.ndarray) -> bool:
        """One sample: the mean rate (rad/s) and specific force (m/s²) over the interval ending at
        ``stamp_ns``. False (ignored) at the last sample's stamp or when not finite; a stamp before
        the last restarts the integration (the bias is kept)."""
        rate, force = np.asarray(rate, dtype=float), np.asarray(force, dtype=float)
        if not (np.all(np.isfinite(rate)) and np.all(np.isfinite(force))):
            return False
        if self._history and stamp_ns < self._history[-1][0]:
            self._history.clear()          # time went backwards (a restarted sim or log): start again
        if not self._history:
            self._history.append((stamp_ns, 0.0, np.zeros(3)))
            self._set_up(force, 1.0)
            return True
        t0, heading, raw = self._history[-1]
        if stamp_ns == t0:
            return False
        dt = (stamp_ns - t0) / 1e9
        w = rate - self.bias
        self._turn_up(w, dt)
        self._set_up(force, min(1.0, dt / self.config.up_time_constant_s))
        roll, pitch = self.tilt()
        # cos θ ≥ 0 here (the pitch comes from atan2 with a non-negative second argument); a rover
        # on its side (θ → 90°) has no heading to speak of, so the division is bounded there.
        heading += float((w[1] * math.sin(roll) + w[2] * math.cos(roll)) / max(math.cos(pitch), 1e-3)) * dt
        self._history.append((stamp_ns, heading, raw + rate * dt))
        while self._history and self._history[0][0] < stamp_ns - self.config.history_s * 1e9:
            self._history.popleft()
        return True

    def _turn_up(self, w: np.ndarray, dt: float) -> None:
        """The vertical as the body turns: a fixed direction seen from a body turning at ω turns
        at −ω (Rodrigues, exact for a constant rate over the interval)."""
        speed = float(np.linalg.norm(w))
        if speed == 0:
            return
        angle, k, u = speed * dt, -w / speed, self.up
        self.up = u * math.cos(angle) + np.cross(k, u) * math.sin(angle) + k * np.dot(k, u) * (1 - math.cos(angle))

    def _set_up(self, force: np.ndarray, weight: float) -> None:
        n = np.linalg.norm(force)
        if n > 0:
            up = (1 - weight) * self.up + weight * force / n
            self.up = up / np.linalg.norm(up)

    def tilt(self) -> tuple[float, float]:
        """(roll, pitch) of the body from the vertical, rad (REP-103: pitch positive nose down)."""
        ux, uy, uz = self.up
        return math.atan2(uy, uz), math.atan2(-ux, math.hypot(uy, uz))

    def covers(self, t0_ns: int, t1_ns: int) -> bool:
        return bool(self._history) and self._history[0][0] <= t0_ns and t1_ns <= self._history[-1][0]

    def _at(self, stamp_ns: int) -> tuple[float, np.ndarray]:
        i = bisect.bisect_left(self._history, stamp_ns, key=lambda h: h[0])
        if i < len(self._history) and self._history[i][0] == stamp_ns:
            return self._history[i][1], self._history[i][2]
        (ta, ha, ra), (tb, hb, rb) = self._history[i - 1], self._history[i]
        f = (stamp_ns - ta) / (tb - ta)
        return ha + f * (hb - ha), ra + f * (rb - ra)

    def change(self, t0_ns: int, t1_ns: int) -> tuple[float, float]:
        """The heading turned from ``t0_ns`` to ``t1_ns`` (rad, positive left) and its variance;
        call only where :meth:`covers`."""
        (h0, _), (h1, _) = self._at(t0_ns), self._at(t1_ns)
        dt = (t1_ns - t0_ns) / 1e9
        # The bias error is the same at every step, so the heading's error from it grows as
        # σ_b · T since the last still interval: this step adds σ_b² ((T + dt)² − T²).
        tau = self._moving_s
        self._moving_s += dt
        var = self.config.noise_density**2 * dt + self.bias_uncertainty() ** 2 * (2 * tau * dt + dt * dt)
        return h1 - h0, var

    def still(self, t0_ns: int, t1_ns: int) -> bool:
        """The wheels stood still from ``t0_ns`` to ``t1_ns``: unless the gyro turned faster than
        ``still_max_rate`` meanwhile (the body slid or swung with its wheels stopped: False, nothing
        learnt, and the caller counts the turn), the mean rate there is the bias (plus noise),
        folded into the estimate. Call only where :meth:`covers`."""
        (h0, r0), (h1, r1) = self._at(t0_ns), self._at(t1_ns)
        dt = (t1_ns - t0_ns) / 1e9
        if abs(h1 - h0) > self.config.still_max_rate * dt:
            return False
        keep = max(0.0, 1.0 - dt / self.config.bias_window_s)   # forget slowly: the bias wanders
        self._still_sum = self._still_sum * keep + (r1 - r0)
        self._still_s = self._still_s * keep + dt
        self._moving_s = 0.0
        c = self.config
        if c.bias_sigma == 0:
            return True
        noise_var = c.noise_density**2 / self._still_s          # of the mean rate over the still time
        self.bias = self._still_sum / self._still_s * (c.bias_sigma**2 / (c.bias_sigma**2 + noise_var))
        return True

    def bias_uncertainty(self) -> float:
        """σ of the bias after what the still intervals told, rad/s."""
        c = self.config
        if self._still_s <= 0 or c.noise_density == 0:
            return c.bias_sigma if self._still_s <= 0 else 0.0
        noise_var = c.noise_density**2 / self._still_s
        return math.sqrt(c.bias_sigma**2 * noise_var / (c.bias_sigma**2 + noise_var))
