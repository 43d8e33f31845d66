"""Navigation: odometry, occupancy grids and paths."""

from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

from sojourn.core.message import Array, Message
from sojourn.schemas.geometry import Pose, PoseStamped, Quaternion, Twist, Vector3
from sojourn.schemas.std import Header


def _zero6() -> np.ndarray:
    return np.zeros((6, 6))


class PoseWithCovariance(Message):
    """A pose and its 6×6 covariance over (x, y, z, roll, pitch, yaw). ROS flattens the same
    matrix row-major into 36 numbers; here it keeps its shape."""

    __type_name__ = "sojourn/PoseWithCovariance"
    pose: Pose = Field(default_factory=Pose)
    covariance: Array("float64", 6, 6) = Field(default_factory=_zero6)


class TwistWithCovariance(Message):
    __type_name__ = "sojourn/TwistWithCovariance"
    twist: Twist = Field(default_factory=Twist)
    covariance: Array("float64", 6, 6) = Field(default_factory=_zero6)


class Odometry(Message):
    """An estimate of ``child_frame_id``'s pose in ``header.frame_id`` (usually odom → base_link)
    and of its velocity expressed in ``child_frame_id``, as ROS's nav_msgs/Odometry."""

    __type_name__ = "sojourn/Odometry"
    header: Header = Field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = Field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = Field(default_factory=TwistWithCovariance)


class MapMetaData(Message):
    """Grid geometry: cell size in metres, size in cells, and the pose of cell (0, 0)'s corner."""

    __type_name__ = "sojourn/MapMetaData"
    resolution: float = Field(gt=0)
    width: int = Field(ge=0)
    height: int = Field(ge=0)
    origin: Pose = Field(default_factory=Pose)


class OccupancyGrid(Message):
    """A 2D occupancy map as ROS's nav_msgs/OccupancyGrid: ``data`` is height×width int8, row 0 at
    the origin (the lowest y), values 0–100 the probability of occupancy in percent, -1 unknown."""

    __type_name__ = "sojourn/OccupancyGrid"
    header: Header = Field(default_factory=Header)
    info: MapMetaData
    data: Array("int8", None, None)

    @model_validator(mode="after")
    def _shape(self) -> "OccupancyGrid":
        if self.data.shape != (self.info.height, self.info.width):
            raise ValueError(f"data is {self.data.shape}, info says {(self.info.height, self.info.width)}")
        return self


class Path(Message):
    """A trajectory: stamped poses in ``header.frame_id``."""

    __type_name__ = "sojourn/Path"
    header: Header = Field(default_factory=Header)
    poses: list[PoseStamped] = Field(default_factory=list)

    @classmethod
    def from_points(cls, header: Header, points, end_yaw: float | None = None) -> "Path":
        """A path through (x, y) ``points``, each pose facing along the segment it starts (the
        last along the segment it ends, or ``end_yaw``), every pose with ``header``."""
        xy = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(xy) == 0:
            return cls(header=header)
        d = np.diff(xy, axis=0)
        yaw = np.arctan2(d[:, 1], d[:, 0])
        yaw = np.append(yaw, yaw[-1] if len(yaw) else 0.0)
        if end_yaw is not None:
            yaw[-1] = end_yaw
        return cls(header=header, poses=[
            PoseStamped(header=header, pose=Pose(position=Vector3(x=float(x), y=float(y)),
                                                 orientation=Quaternion.from_yaw(float(a))))
            for (x, y), a in zip(xy, yaw)])
