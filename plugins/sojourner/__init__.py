"""The Sojourner-like rover's description: its drive-train geometry, joint names and drive
command, shared by the simulator, the controller and the odometry (like a ROS *_description
package). Dimensions from the thesis, §6.1: l1 = 0.22 m, l2 = 0.20 m, l3 = 0.36 m.

Frame: base_link at the centre of the middle axle, x forward, y left, z up (REP-103), as the
thesis's Figure 6.6.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sojourn.core.message import Array, Message
from sojourn.schemas import Header

# Order of every per-wheel array: left side front to rear, then right side front to rear.
WHEELS = ("front_left", "middle_left", "rear_left", "front_right", "middle_right", "rear_right")
STEERED = ("front_left", "rear_left", "front_right", "rear_right")
WHEEL_JOINTS = tuple(f"wheel_{w}" for w in WHEELS)    # continuous joints, rad and rad/s
STEER_JOINTS = tuple(f"steer_{w}" for w in STEERED)   # revolute joints, rad, ±max_steer


class RoverGeometry(BaseModel):
    """The drive-train as the thesis's simplified model (Figure 6.6, Table 6.2)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    l1: float = Field(0.22, gt=0, description="middle axle to front axle, m")
    l2: float = Field(0.20, gt=0, description="middle axle to rear axle, m")
    l3: float = Field(0.36, gt=0, description="track: left to right wheel centres, m")
    wheel_radius: float = Field(0.065, gt=0, description="m")
    max_steer: float = Field(math.radians(60), gt=0, le=math.pi / 2, description="steering limit, rad")

    def wheel_positions(self) -> dict[str, np.ndarray]:
        """P_wheel of Table 6.2 in base_link (x, y), by wheel name."""
        x = {"front": self.l1, "middle": 0.0, "rear": -self.l2}
        y = {"left": self.l3 / 2, "right": -self.l3 / 2}
        return {w: np.array([x[w.split("_")[0]], y[w.split("_")[1]]]) for w in WHEELS}


class DriveCommand(Message):
    """What the controller asks of the drive-train: wheel angular velocities (rad/s, positive
    drives forward) in WHEELS order and steering angles (rad, positive turns the wheel to the
    left) in STEERED order."""

    __type_name__ = "sojourner/DriveCommand"
    header: Header = Field(default_factory=Header)
    wheel_velocity: Array("float64", 6)
    steering_angle: Array("float64", 4)
