"""Dead reckoning from the two fixed middle wheels, as the thesis's §3.1 "Odometer" (eqs. 3.1–3.12).

Pure arithmetic, no bus: feed it cumulative wheel angles and stamps, read back the pose in odom,
the velocities and their covariances.

Motion model. Between two samples the rover is taken to drive one arc of a circle (the
thesis's assumption): the arc length is the mean wheel travel Δd (3.1) and its centre angle the
heading change Δψ = (Δd_r − Δd_l) / l3 (3.7). The update is the *exact* arc, not a midpoint or
Euler approximation: the chord of an arc of length Δd and angle Δψ has length
Δd · sin(Δψ/2) / (Δψ/2) and points along the mean heading ψ + Δψ/2. That is the thesis's
construction through the centre of the turn Ĉ with radius r̂ = Δd/Δψ (3.9), written so that
nothing divides by Δψ; for |Δψ| < 1e-4 the factor sin(h)/h is taken from its series
1 − h²/6 (error < 1e-19), which tends to the straight line as Δψ → 0.

Covariance model. Wheel slip makes the errors of Δd and Δψ grow as random walks, so the
variance added per step is proportional to the motion, and the result does not depend on how
often the joints are sampled:

    var(Δd) = distance_sigma² · |Δd|                         distance_sigma: σ after 1 m, m/√m
    var(Δψ) = turn_sigma² · |Δψ| + drift_sigma² · |Δd|       σ after 1 rad turned, rad/√rad,
                                                             and after 1 m driven, rad/√m

and is propagated to the pose with the Jacobians of the arc update: P ← F P Fᵀ + G Q Gᵀ, with
F = ∂(x, y, ψ)'/∂(x, y, ψ) and G = ∂(x, y, ψ)'/∂(Δd, Δψ). The twist covariance is constant.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from sojourn.plugins.sojourner import RoverGeometry

# z, roll and pitch of a planar estimate are not observed: a large variance says "ignore"
# to a fusing filter, as ROS's diff_drive_controller does.
UNOBSERVED = 1e6
_SERIES_BELOW = 1e-4  # |Δψ| under which sin(h)/h and its derivative come from their series


@dataclass(frozen=True)
class NoiseModel:
    """Random-walk slip model (see the module docstring) and the constant twist uncertainty."""

    distance_sigma: float = 0.05   # m/√m: σ of the distance after 1 m driven
    turn_sigma: float = 0.05       # rad/√rad: σ of the heading after 1 rad turned
    drift_sigma: float = 0.02      # rad/√m: σ of the heading after 1 m driven straight
    linear_sigma: float = 0.05     # m/s, of vx and vy
    angular_sigma: float = 0.1     # rad/s, of ωz


class Update(enum.Enum):
    INIT = "init"        # the first sample: taken as the reference, no motion
    RESET = "reset"      # time went backwards: the estimate restarts at the origin from this sample
    MOVED = "moved"      # integrated one step
    STALE = "stale"      # same stamp as the last sample: ignored (its motion counts at the next one)


def _sinc_half(dpsi: float) -> tuple[float, float]:
    """s = sin(h)/h with h = Δψ/2, and ds/dΔψ."""
    h = dpsi / 2
    if abs(dpsi) < _SERIES_BELOW:
        return 1 - h * h / 6, -h / 6          # d/dh (1 − h²/6) = −h/3, times dh/dΔψ = 1/2
    return math.sin(h) / h, (h * math.cos(h) - math.sin(h)) / (2 * h * h)


Pose2 = tuple[float, float, float]   # x, y, ψ


def arc(x: float, y: float, yaw: float, dd: float, dpsi: float) -> tuple[Pose2, np.ndarray, np.ndarray]:
    """The pose after an arc of length ``dd`` turning ``dpsi`` (the exact arc, see the module
    docstring), and the Jacobians F = ∂pose'/∂(x, y, ψ) and G = ∂pose'/∂(Δd, Δψ)."""
    s, ds = _sinc_half(dpsi)
    chord, heading = dd * s, yaw + dpsi / 2
    c, sn = math.cos(heading), math.sin(heading)
    F = np.array([[1.0, 0.0, -chord * sn],
                  [0.0, 1.0, chord * c],
                  [0.0, 0.0, 1.0]])
    G = np.array([[s * c, dd * ds * c - chord * sn / 2],
                  [s * sn, dd * ds * sn + chord * c / 2],
                  [0.0, 1.0]])
    return (x + chord * c, y + chord * sn, yaw + dpsi), F, G


class DeadReckoning:
    """Integrates cumulative middle-wheel angles (rad, positive drives forward) into a pose.

    ``radius_scale`` multiplies the geometry's wheel radius: 1.0 is a perfect calibration,
    anything else lets a caller model a wrong radius (e.g. worn or sinking wheels)."""

    def __init__(self, geometry: RoverGeometry | None = None, radius_scale: float = 1.0,
                 noise: NoiseModel | None = None):
        self.geometry = geometry or RoverGeometry()
        if not radius_scale > 0:
            raise ValueError(f"radius_scale must be positive, got {radius_scale!r}")
        self.radius = self.geometry.wheel_radius * radius_scale
        self.noise = noise or NoiseModel()
        self.resets = 0
        self.reset()

    def reset(self) -> None:
        """Back to the origin with no reference sample: the next update initialises."""
        self.x = self.y = self.yaw = 0.0
        self.v = self.omega = 0.0
        self.cov = np.zeros((3, 3))   # over (x, y, ψ)
        self.distance = 0.0           # |Δd| summed: the odometer reading, m
        self.stamp: int | None = None
        self._angles: tuple[float, float] | None = None

    @property
    def angles(self) -> tuple[float, float] | None:
        """The last sample's (left, right) wheel angles; None before the first."""
        return self._angles

    def update(self, left_rad: float, right_rad: float, stamp_ns: int,
               heading_change: tuple[float, float] | None = None) -> Update:
        """One sample of the cumulative wheel angles. ``heading_change``: (Δψ, its variance) since
        the previous sample from another sensor (a gyro), used instead of the wheels' difference."""
        if not (math.isfinite(left_rad) and math.isfinite(right_rad)):
            raise ValueError(f"wheel angles must be finite, got {left_rad!r}, {right_rad!r}")
        result = Update.INIT
        if self.stamp is not None and stamp_ns < self.stamp:
            # A sim or a log restarted: the old reference means nothing any more.
            self.reset()
            self.resets += 1
            result = Update.RESET
        if self.stamp is None:
            self.stamp, self._angles = stamp_ns, (left_rad, right_rad)
            return result
        if stamp_ns == self.stamp:
            return Update.STALE
        dt = (stamp_ns - self.stamp) / 1e9
        d_left = (left_rad - self._angles[0]) * self.radius
        d_right = (right_rad - self._angles[1]) * self.radius
        self.stamp, self._angles = stamp_ns, (left_rad, right_rad)
        dd, dpsi = (d_left + d_right) / 2, (d_right - d_left) / self.geometry.l3   # (3.1), (3.7)
        dpsi_var = None
        if heading_change is not None:
            dpsi, dpsi_var = heading_change
        self.step(dd, dpsi, dpsi_var)
        self.v, self.omega = dd / dt, dpsi / dt                                      # (3.11), (3.12)
        return Update.MOVED

    def step(self, dd: float, dpsi: float, dpsi_var: float | None = None) -> None:
        """Drive one arc of length ``dd`` (m) turning ``dpsi`` (rad, positive left); ``dpsi_var``
        replaces the wheels' slip model for the heading's variance (a gyro's)."""
        (self.x, self.y, yaw), F, G = arc(self.x, self.y, self.yaw, dd, dpsi)
        n = self.noise
        if dpsi_var is None:
            dpsi_var = n.turn_sigma**2 * abs(dpsi) + n.drift_sigma**2 * abs(dd)
        Q = np.diag([n.distance_sigma**2 * abs(dd), dpsi_var])
        self.cov = F @ self.cov @ F.T + G @ Q @ G.T
        self.yaw = math.remainder(yaw, math.tau)   # kept in [−π, π]
        self.distance += abs(dd)

    def pose_covariance(self) -> np.ndarray:
        """6×6 over (x, y, z, roll, pitch, yaw), as Odometry.pose.covariance."""
        out = np.diag([0.0, 0.0, UNOBSERVED, UNOBSERVED, UNOBSERVED, 0.0])
        idx = [0, 1, 5]
        out[np.ix_(idx, idx)] = self.cov
        return out

    def twist_covariance(self) -> np.ndarray:
        """6×6 over (vx, vy, vz, ωx, ωy, ωz) in base_link; constant."""
        n = self.noise
        return np.diag([n.linear_sigma**2, n.linear_sigma**2, UNOBSERVED, UNOBSERVED, UNOBSERVED, n.angular_sigma**2])
