"""The wheel encoders as the odometry sees them: wheel slip on soil and a finite resolution.

DART's Coulomb contact hardly slips: a wheel's joint angle times its radius is, within a
fraction of a percent, the ground it covered. Martian soil does not behave so (the thesis's
odometer was 4.04 m off on average over its track), so the slip is modelled *explicitly* here,
on the measurement side, and honestly labelled as such: the physics wheel rolls without slip, and
the encoder reports the rotation a slipping wheel would have made for the same ground travel.

Slip ratio (the usual driving definition): s = (r·θ − d) / (r·θ), so a wheel that covers d turns
θ = d / (r·(1 − s)). Every wheel has its own s, an Ornstein-Uhlenbeck process *in distance*
(seeded), so it varies along the drive and not with the sampling rate::

    target = mean + slope_gain · sin(pitch) + turn_gain · |curvature|
    ds     = (target − s) · |dx| / correlation_m + sigma · sqrt(2 |dx| / correlation_m) · N(0, 1)

where pitch is base_link's nose-up angle signed by the driving direction (uphill slips more,
downhill less), curvature = |ω| / |v| of base_link (1/m: turns scrub), dx the wheel's ground
travel. s is clamped to [min_slip, max_slip]. Encoder angle increments are the true ones divided by
(1 − s); the published angle is then quantised to ``ticks_per_rev`` (floor, like a counter).
The wheel-radius calibration error belongs to the odometry (``wheel_odometry``'s radius_scale).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class SlipModel(BaseModel):
    """Per-wheel slip ratio on soil; ``mean: 0`` and ``sigma: 0`` (the defaults) turn it off."""

    model_config = ConfigDict(extra="forbid")
    mean: float = Field(0.0, ge=-0.5, lt=0.5, description="mean slip ratio on flat ground, straight (0.03 = 3 %)")
    sigma: float = Field(0.0, ge=0, lt=0.5, description="stationary σ of each wheel's slip ratio")
    correlation_m: float = Field(2.0, gt=0, description="distance over which a wheel's slip decorrelates, m")
    slope_gain: float = Field(0.0, description="extra slip per unit sin(pitch) driving uphill (less downhill)")
    turn_gain: float = Field(0.0, ge=0, description="extra slip per 1/m of path curvature")
    min_slip: float = Field(-0.2, ge=-0.9, le=0, description="clamp: skidding downhill")
    max_slip: float = Field(0.5, ge=0, lt=0.95, description="clamp: spinning in place")
    seed: int = Field(0, description="the same seed and drive give the same encoder sequence")

    @property
    def enabled(self) -> bool:
        return self.mean != 0 or self.sigma != 0 or self.slope_gain != 0 or self.turn_gain != 0


class Encoders:
    """Turns the true wheel angles into encoder readings; call :meth:`update` as the physics runs
    (any rate: every increment of the true angle is converted with the slip of that moment)."""

    def __init__(self, n_wheels: int, radius: float, slip: SlipModel | None = None, ticks_per_rev: int = 0):
        self.slip_model = slip or SlipModel()
        self.radius = float(radius)
        self.ticks_per_rev = int(ticks_per_rev)
        self.rng = np.random.default_rng([self.slip_model.seed, 3])
        self.slip = np.full(n_wheels, self.slip_model.mean, dtype=float)
        if self.slip_model.sigma > 0:   # start in the stationary distribution
            self.slip += self.slip_model.sigma * self.rng.standard_normal(n_wheels)
        self._clamp()
        self.angle = np.zeros(n_wheels)            # unquantised encoder angle, rad
        self._true: np.ndarray | None = None
        self._started = False

    def _clamp(self) -> None:
        np.clip(self.slip, self.slip_model.min_slip, self.slip_model.max_slip, out=self.slip)

    def update(self, true_angles: np.ndarray, pitch: float = 0.0, curvature: float = 0.0) -> None:
        true_angles = np.asarray(true_angles, dtype=float)
        if self._true is None:      # the first sample, or the wheels' angles were reset
            if not self._started:   # the count starts at the true angle, then keeps counting
                self.angle, self._started = true_angles.copy(), True
            self._true = true_angles.copy()
            return
        d_theta = true_angles - self._true
        self._true = true_angles.copy()
        m = self.slip_model
        if not m.enabled:
            self.angle += d_theta
            return
        self.angle += d_theta / (1.0 - self.slip)
        dx = np.abs(d_theta) * self.radius
        if not dx.any():
            return
        target = m.mean + m.slope_gain * pitch + m.turn_gain * abs(curvature)
        a = np.minimum(dx / m.correlation_m, 1.0)
        noise = m.sigma * np.sqrt(2 * a) * self.rng.standard_normal(len(dx)) if m.sigma > 0 else 0.0
        self.slip += (target - self.slip) * a + noise
        self._clamp()

    def angles(self) -> np.ndarray:
        """The published encoder angles, rad: quantised to whole ticks if ticks_per_rev > 0."""
        if self.ticks_per_rev <= 0:
            return self.angle.copy()
        tick = 2 * math.pi / self.ticks_per_rev
        return np.floor(self.angle / tick + 1e-9) * tick

    def velocity_factor(self) -> np.ndarray:
        """Measured / true wheel velocity: 1 / (1 − s)."""
        return 1.0 / (1.0 - self.slip)
