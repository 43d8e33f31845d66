"""The rover's inertial measurement unit: a three-axis gyro and accelerometer at base_link.

Like a real strapdown IMU, which integrates over its sample interval and reports delta angles and
delta velocities, each sample is the *mean* over the interval since the previous one, taken from
the physics' true states at the two ends: the rotation between them (as a rotation vector in the
body frame, divided by Δt) and the change of world velocity (rotated into the body frame at the
interval's middle, minus gravity: the specific force, +g upwards at rest). No per-step work, and
integrating the samples gives back the true attitude change up to the noise, however coarse the
sampling.

Noise, per axis, seeded (the usual continuous-time model, IEEE Std 952-1997 and Woodman 2007,
"An introduction to inertial navigation", §4–5)::

    measured = true + bias + white,  white ~ N(0, density² / Δt)
    bias     = turn-on bias (N(0, bias_sigma²), drawn once) + a random walk of bias_walk · √t

Defaults are those of a navigation-grade fibre-optic IMU of the class the Mars Exploration
Rovers and Curiosity carry (the Litton/Northrop LN-200: angle random walk 0.07°/√h, bias 1°/h,
accelerometer 0.3 mg bias; Maimone et al. 2007, "Two years of visual odometry on the Mars
Exploration Rovers", and the LN-200 data sheet). Sojourner itself had a rate gyro for its heading
(Matthies et al. 1995, "Mars microrover navigation: performance evaluation and enhancement").
``enabled: false`` (the default) publishes nothing, so the thesis's runs stay as they were.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.spatial.transform import Rotation

_DEG_PER_H = math.pi / 180 / 3600          # °/h in rad/s
_DEG_PER_SQRT_H = math.pi / 180 / 60       # °/√h in rad/√s
_MG = 9.80665e-3                           # one milli-g in m/s²


class ImuModel(BaseModel):
    """The IMU's noise, per axis; all zero gives exact mean rates and specific forces."""

    model_config = ConfigDict(extra="forbid")
    enabled: bool = Field(False, description="publish Imu messages on `imu` with the joint states")
    frame: str = Field("base_link", description="frame_id of the samples (the IMU sits at base_link)")
    gyro_noise_density: float = Field(0.07 * _DEG_PER_SQRT_H, ge=0,
                                      description="angle random walk, rad/√s (0.07°/√h)")
    gyro_bias_sigma: float = Field(1.0 * _DEG_PER_H, ge=0, description="σ of the turn-on bias, rad/s (1°/h)")
    gyro_bias_walk: float = Field(0.1 * _DEG_PER_H / math.sqrt(60), ge=0,
                                  description="bias random walk, rad/s per √s (0.1°/h per √min)")
    accel_noise_density: float = Field(0.05 * _MG, ge=0, description="velocity random walk, m/s² per √Hz")
    accel_bias_sigma: float = Field(0.3 * _MG, ge=0, description="σ of the turn-on accelerometer bias, m/s²")
    seed: int = Field(0, description="the same seed and drive give the same samples")


class Imu:
    """Turns the physics' true states at the sample times into IMU samples (see the module docstring)."""

    def __init__(self, model: ImuModel, gravity: np.ndarray):
        self.model = model
        self.gravity = np.asarray(gravity, dtype=float).reshape(3)
        self.rng = np.random.default_rng([model.seed, 5])
        self.gyro_bias = model.gyro_bias_sigma * self.rng.standard_normal(3)
        self.accel_bias = model.accel_bias_sigma * self.rng.standard_normal(3)
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None

    def sample(self, time_s: float, rotation: np.ndarray, velocity_world: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, float] | None:
        """(angular velocity, specific force) in the body frame over the interval ending at
        ``time_s``, and the interval's length; None at the first call (no interval yet) or when no
        time has passed."""
        R, v = np.asarray(rotation, dtype=float), np.asarray(velocity_world, dtype=float)
        last, self._last = self._last, (time_s, R.copy(), v.copy())
        if last is None or time_s <= last[0]:
            return None
        t0, R0, v0 = last
        dt = time_s - t0
        turned = Rotation.from_matrix(R0.T @ R).as_rotvec()       # body frame, rad
        rate = turned / dt
        R_mid = R0 @ Rotation.from_rotvec(turned / 2).as_matrix()
        force = R_mid.T @ ((v - v0) / dt - self.gravity)
        m = self.model
        if m.gyro_bias_walk > 0:
            self.gyro_bias += m.gyro_bias_walk * math.sqrt(dt) * self.rng.standard_normal(3)
        rate = rate + self.gyro_bias + m.gyro_noise_density / math.sqrt(dt) * self.rng.standard_normal(3)
        force = force + self.accel_bias + m.accel_noise_density / math.sqrt(dt) * self.rng.standard_normal(3)
        return rate, force, dt

    def covariances(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The white noise's 3×3 covariances of one sample of rate and of specific force."""
        m = self.model
        return np.eye(3) * m.gyro_noise_density**2 / dt, np.eye(3) * m.accel_noise_density**2 / dt

