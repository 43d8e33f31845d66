"""The standard sojourn message types. Importing this package registers them by name."""

from sojourn.schemas.geometry import (
    Pose, Pose2D, PoseStamped, Quaternion, TFMessage, Transform, TransformStamped, Twist, TwistStamped, Vector3,
)
from sojourn.schemas.nav import MapMetaData, OccupancyGrid, Odometry, Path, PoseWithCovariance, TwistWithCovariance
from sojourn.schemas.sensor import CameraInfo, Image, Imu, JointState, LaserScan, PointCloud
from sojourn.schemas.std import Clock, Header, Log, Time

__all__ = [
    "CameraInfo", "Clock", "Header", "Image", "Imu", "JointState", "LaserScan", "Log", "MapMetaData",
    "OccupancyGrid", "Odometry", "Path", "PointCloud", "Pose", "Pose2D", "PoseStamped",
    "PoseWithCovariance", "Quaternion", "TFMessage", "Time", "Transform", "TransformStamped",
    "Twist", "TwistStamped", "TwistWithCovariance", "Vector3",
]
