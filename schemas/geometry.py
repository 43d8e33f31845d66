"""Geometry: vectors, rotations, poses, velocities and coordinate-frame transforms (REP-103 units)."""

from __future__ import annotations

import math

from pydantic import Field

from sojourn.core.message import Message
from sojourn.schemas.std import Header


class Vector3(Message):
    __type_name__ = "sojourn/Vector3"
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class Quaternion(Message):
    """A rotation as a unit quaternion in (x, y, z, w) order, as in ROS."""

    __type_name__ = "sojourn/Quaternion"
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0

    @classmethod
    def from_yaw(cls, yaw: float) -> "Quaternion":
        return cls(z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def yaw(self) -> float:
        return math.atan2(2 * (self.w * self.z + self.x * self.y), 1 - 2 * (self.y**2 + self.z**2))


class Pose(Message):
    __type_name__ = "sojourn/Pose"
    position: Vector3 = Field(default_factory=Vector3)
    orientation: Quaternion = Field(default_factory=Quaternion)


class PoseStamped(Message):
    __type_name__ = "sojourn/PoseStamped"
    header: Header = Field(default_factory=Header)
    pose: Pose = Field(default_factory=Pose)


class Pose2D(Message):
    """A planar pose: position in metres, heading ``theta`` in radians (counter-clockwise from x)."""

    __type_name__ = "sojourn/Pose2D"
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0


class Twist(Message):
    """Linear (m/s) and angular (rad/s) velocity."""

    __type_name__ = "sojourn/Twist"
    linear: Vector3 = Field(default_factory=Vector3)
    angular: Vector3 = Field(default_factory=Vector3)


class TwistStamped(Message):
    """A velocity in ``header.frame_id`` at ``header.stamp``; cmd_vel, as in ROS 2 Jazzy's nav2.
    The stamp says which state the command was computed from (a simulator in lockstep uses it)."""

    __type_name__ = "sojourn/TwistStamped"
    header: Header = Field(default_factory=Header)
    twist: Twist = Field(default_factory=Twist)


class Transform(Message):
    __type_name__ = "sojourn/Transform"
    translation: Vector3 = Field(default_factory=Vector3)
    rotation: Quaternion = Field(default_factory=Quaternion)


class TransformStamped(Message):
    """The pose of ``child_frame_id`` in ``header.frame_id`` (maps child coordinates into the parent)."""

    __type_name__ = "sojourn/TransformStamped"
    header: Header = Field(default_factory=Header)
    child_frame_id: str
    transform: Transform = Field(default_factory=Transform)


class TFMessage(Message):
    """A batch of transforms, published on the ``tf`` (dynamic) and ``tf_static`` keys."""

    __type_name__ = "sojourn/TFMessage"
    transforms: list[TransformStamped] = Field(default_factory=list)
