"""Sensor data: joint states, inertial measurements, planar laser scans, point clouds, images and
camera calibration."""

from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

from sojourn.core.message import Array, Message
from sojourn.schemas.geometry import Quaternion, Vector3
from sojourn.schemas.std import Header


def _empty(dtype: str):
    return lambda: np.zeros(0, dtype=dtype)


class JointState(Message):
    """Joint positions (rad or m), velocities and efforts; each array is empty or one per name."""

    __type_name__ = "sojourn/JointState"
    header: Header = Field(default_factory=Header)
    name: list[str] = Field(default_factory=list)
    position: Array("float64", None) = Field(default_factory=_empty("float64"))
    velocity: Array("float64", None) = Field(default_factory=_empty("float64"))
    effort: Array("float64", None) = Field(default_factory=_empty("float64"))

    @model_validator(mode="after")
    def _lengths(self) -> "JointState":
        for field in ("position", "velocity", "effort"):
            n = len(getattr(self, field))
            if n not in (0, len(self.name)):
                raise ValueError(f"{field} has {n} values for {len(self.name)} joint names")
        return self


def _unknown3() -> np.ndarray:
    m = np.zeros((3, 3))
    m[0, 0] = -1.0   # sensor_msgs/Imu's convention: element 0 at -1 means "not provided"
    return m


class Imu(Message):
    """An inertial measurement, as ROS's sensor_msgs/Imu: the angular velocity (rad/s) and the
    linear acceleration (m/s², the specific force: gravity included, +g upwards at rest) in the
    header's frame, and an optional orientation. A covariance is 3×3 (ROS flattens it into 9
    numbers); one whose element [0, 0] is -1 says that quantity is not provided (REP-145)."""

    __type_name__ = "sojourn/Imu"
    header: Header = Field(default_factory=Header)
    orientation: Quaternion = Field(default_factory=Quaternion)
    orientation_covariance: Array("float64", 3, 3) = Field(default_factory=_unknown3)
    angular_velocity: Vector3 = Field(default_factory=Vector3)
    angular_velocity_covariance: Array("float64", 3, 3) = Field(default_factory=lambda: np.zeros((3, 3)))
    linear_acceleration: Vector3 = Field(default_factory=Vector3)
    linear_acceleration_covariance: Array("float64", 3, 3) = Field(default_factory=lambda: np.zeros((3, 3)))


class LaserScan(Message):
    """A planar range scan, as ROS's sensor_msgs/LaserScan. Beam i points at
    ``angle_min + i * angle_increment`` (rad, counter-clockwise, 0 = the frame's x axis).
    A range outside [range_min, range_max], inf or NaN means no return."""

    __type_name__ = "sojourn/LaserScan"
    header: Header = Field(default_factory=Header)
    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float = 0.0
    scan_time: float = 0.0
    range_min: float
    range_max: float
    ranges: Array("float32", None)
    intensities: Array("float32", None) = Field(default_factory=_empty("float32"))

    @model_validator(mode="after")
    def _consistent(self) -> "LaserScan":
        if len(self.intensities) not in (0, len(self.ranges)):
            raise ValueError(f"{len(self.intensities)} intensities for {len(self.ranges)} ranges")
        if self.angle_increment == 0 and len(self.ranges) > 1:
            raise ValueError("angle_increment is 0 with more than one beam")
        return self

    def bearings(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))

    def valid(self) -> np.ndarray:
        """Mask of beams with a usable return."""
        r = self.ranges
        return np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max)

    def points(self) -> np.ndarray:
        """The valid returns as an (N, 2) array of x, y in the scan's frame."""
        ok = self.valid()
        a, r = self.bearings()[ok], self.ranges[ok].astype(np.float64)
        return np.column_stack([r * np.cos(a), r * np.sin(a)])


class PointCloud(Message):
    """An unordered point cloud: ``points`` is N×3 float32 (x, y, z in metres in the header's
    frame); ``fields`` holds optional per-point channels (intensity, rgb, ...), each of length N."""

    __type_name__ = "sojourn/PointCloud"
    header: Header = Field(default_factory=Header)
    points: Array("float32", None, 3)
    fields: dict[str, Array(None, None)] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _lengths(self) -> "PointCloud":
        for name, values in self.fields.items():
            if len(values) != len(self.points):
                raise ValueError(f"field {name!r} has {len(values)} values for {len(self.points)} points")
        return self


# ROS image encodings -> (numpy dtype, channels)
IMAGE_ENCODINGS: dict[str, tuple[str, int]] = {
    "mono8": ("uint8", 1), "mono16": ("uint16", 1), "8UC1": ("uint8", 1), "16UC1": ("uint16", 1),
    "32FC1": ("float32", 1), "rgb8": ("uint8", 3), "bgr8": ("uint8", 3), "rgba8": ("uint8", 4),
    "bgra8": ("uint8", 4), "8UC3": ("uint8", 3),
}


def _fits(data: np.ndarray, dtype: np.dtype) -> bool:
    """Whether ``data`` converts to ``dtype`` without changing a value's meaning."""
    if dtype.kind == "f":
        return data.dtype.kind in "biuf"
    if data.dtype.kind not in "biu":
        return False
    info = np.iinfo(dtype)
    return data.size == 0 or (int(data.min()) >= info.min and int(data.max()) <= info.max)


class Image(Message):
    """An uncompressed image. ``data`` is H×W (one channel) or H×W×C with the dtype the
    ``encoding`` implies (ROS names: mono8, mono16, 16UC1, 32FC1, rgb8, bgr8, rgba8, ...).
    Depth images are 32FC1 in metres or 16UC1 in millimetres, as in REP-118."""

    __type_name__ = "sojourn/Image"
    header: Header = Field(default_factory=Header)
    height: int = Field(ge=0)
    width: int = Field(ge=0)
    encoding: str
    data: Array(None, None, None) | Array(None, None, None, None)

    @model_validator(mode="after")
    def _consistent(self) -> "Image":
        if self.encoding not in IMAGE_ENCODINGS:
            raise ValueError(f"unknown encoding {self.encoding!r}; known: {', '.join(IMAGE_ENCODINGS)}")
        dtype, channels = IMAGE_ENCODINGS[self.encoding]
        want = (self.height, self.width) if channels == 1 else (self.height, self.width, channels)
        if self.data.dtype != np.dtype(dtype) and _fits(self.data, np.dtype(dtype)):
            self.data = self.data.astype(dtype)  # plain JSON lists arrive as float64 / int64
        if self.data.shape != want or self.data.dtype != np.dtype(dtype):
            raise ValueError(f"{self.encoding} needs {dtype} data of shape {want}, got {self.data.dtype} {self.data.shape}")
        return self

    @property
    def step(self) -> int:
        """Bytes per row."""
        return self.width * self.data.itemsize * (self.data.shape[2] if self.data.ndim == 3 else 1)

    @classmethod
    def from_array(cls, data: np.ndarray, encoding: str, header: Header | None = None) -> "Image":
        return cls(header=header or Header(), height=data.shape[0], width=data.shape[1], encoding=encoding, data=data)


class CameraInfo(Message):
    """Pinhole calibration, as ROS 2's sensor_msgs/CameraInfo: intrinsics ``k`` (3×3), distortion
    ``d`` for ``distortion_model`` (plumb_bob: k1 k2 t1 t2 k3), rectification ``r`` (3×3) and
    projection ``p`` (3×4; for the right camera of a stereo pair p[0,3] = -fx * baseline)."""

    __type_name__ = "sojourn/CameraInfo"
    header: Header = Field(default_factory=Header)
    height: int = Field(ge=0)
    width: int = Field(ge=0)
    distortion_model: str = "plumb_bob"
    d: Array("float64", None) = Field(default_factory=_empty("float64"))
    k: Array("float64", 3, 3)
    r: Array("float64", 3, 3) = Field(default_factory=lambda: np.eye(3))
    p: Array("float64", 3, 4)
