"""Shared by test_foxglove.py and test_recording.py: sample messages and small bus helpers."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from sojourn.schemas import (
    CameraInfo, Clock, Header, Image, JointState, LaserScan, Log, MapMetaData, OccupancyGrid, Odometry, Path as PathMsg,
    PointCloud, Pose, PoseStamped, Quaternion, TFMessage, Transform, TransformStamped, Twist, Vector3,
)
from sojourn.schemas.nav import PoseWithCovariance, TwistWithCovariance

# Foxglove's official JSON Schemas, read (never copied) to check our schemas against: beside the
# checkout by default, or wherever SOJOURN_FOXGLOVE_SCHEMAS points (a clone elsewhere).
FOXGLOVE_SCHEMAS = Path(os.environ.get("SOJOURN_FOXGLOVE_SCHEMAS",
                                       Path(__file__).resolve().parents[1] / ".." / "shared" / "foxglove-schemas"))
T0 = 1_700_000_000_123_456_789


def _h(frame: str = "base_link", dt_ns: int = 0) -> Header:
    return Header(stamp=T0 + dt_ns, frame_id=frame)


def scan(i: int = 0) -> LaserScan:
    ranges = np.linspace(0.5, 5.0, 31, dtype=np.float32) + np.float32(i) * np.float32(0.01)
    ranges[[3, 7]] = np.inf       # no return
    ranges[11] = np.nan           # invalid
    return LaserScan(header=_h("laser", i * 100_000_000), angle_min=-1.5, angle_max=1.5, angle_increment=0.1,
                     time_increment=1e-5, scan_time=0.1, range_min=0.1, range_max=float("inf"), ranges=ranges,
                     intensities=np.arange(31, dtype=np.float32) / 3)


def samples() -> dict[str, object]:
    """One or more messages of every mapped type, with the awkward cases, plus unmapped ones."""
    rng = np.random.default_rng(7)
    n = 6
    q = Quaternion.from_yaw(0.3)
    return {
        "scan": scan(),
        "scan_empty": LaserScan(angle_min=0.0, angle_max=0.0, angle_increment=0.0, range_min=0.0, range_max=1.0,
                                ranges=np.zeros(0, np.float32)),
        "cloud": PointCloud(header=_h("lidar"), points=rng.normal(size=(n, 3)).astype(np.float32), fields={
            "intensity": rng.random(n).astype(np.float32), "ring": np.arange(n, dtype=np.uint16),
            "t": rng.random(n), "label": np.arange(n, dtype=np.int8),
            # no Foxglove numeric type: kept under "sojourn"
            "id": np.arange(n, dtype=np.int64), "valid": np.ones(n, bool), "h": np.ones(n, np.float16),
            "big": np.array([2**63 + 5] * n, np.uint64)}),
        "cloud_empty": PointCloud(points=np.zeros((0, 3), np.float32)),
        "image_mono16": Image.from_array(np.arange(12, dtype=np.uint16).reshape(3, 4) * 1000, "mono16", _h("cam")),
        "image_rgb8": Image.from_array(rng.integers(0, 255, (4, 5, 3), dtype=np.uint8), "rgb8", _h("cam")),
        "image_depth": Image.from_array(np.array([[1.5, np.nan], [np.inf, 0.25]], np.float32), "32FC1", _h("cam")),
        "camera_info": CameraInfo(header=_h("cam"), height=480, width=640, d=np.array([0.1, -0.2, 0.0, 0.0, 0.01]),
                                  k=np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]),
                                  p=np.array([[500.0, 0, 320, -25], [0, 500, 240, 0], [0, 0, 1, 0]])),
        "tf": TFMessage(transforms=[
            TransformStamped(header=_h("odom"), child_frame_id="base_link",
                             transform=Transform(translation=Vector3(x=1.0, y=-2.0), rotation=q)),
            TransformStamped(header=_h("base_link", 5), child_frame_id="laser",
                             transform=Transform(translation=Vector3(x=0.2, z=0.3)))]),
        "grid": OccupancyGrid(header=_h("map"), info=MapMetaData(
            resolution=0.05, width=4, height=3, origin=Pose(position=Vector3(x=-1.0, y=-0.5), orientation=q)),
            data=np.array([[0, 100, -1, 50], [1, 2, 3, 4], [-1, -1, 0, 0]], np.int8)),
        "grid_zero_width": OccupancyGrid(info=MapMetaData(resolution=0.1, width=0, height=2),
                                         data=np.zeros((2, 0), np.int8)),
        "path": PathMsg(header=_h("map"), poses=[PoseStamped(header=_h("map", i), pose=Pose(position=Vector3(x=i)))
                                                 for i in range(3)]),
        "pose": PoseStamped(header=_h("map"), pose=Pose(position=Vector3(x=1, y=2, z=3), orientation=q)),
        "odom": Odometry(header=_h("odom"), child_frame_id="base_link",
                         pose=PoseWithCovariance(pose=Pose(position=Vector3(x=3.0)), covariance=np.diag([0.1] * 6)),
                         twist=TwistWithCovariance(twist=Twist(linear=Vector3(x=0.5), angular=Vector3(z=0.1)),
                                                   covariance=np.full((6, 6), -1.0))),
        "log": Log(stamp=T0, level=Log.WARN, name="scanner", msg="close!", file="a.py", function="tick", line=12),
        "log_odd_level": Log(stamp=T0, level=25, name="x", msg="between info and warning"),
        "joint_state": JointState(header=_h(), name=["a", "b"], position=np.array([0.1, np.nan]),
                                  velocity=np.array([np.inf, -np.inf])),
        "clock": Clock(clock=T0),
        "twist": Twist(linear=Vector3(x=1.0)),
    }


def wait_until(predicate, timeout_s: float = 5.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


def wait_matched(publisher, timeout_s: float = 5.0) -> None:
    """Until the publisher's session knows a subscriber for its key (else the first puts vanish)."""
    wait_until(lambda: publisher.matching_status.matching, timeout_s, f"a subscriber of {publisher.key_expr}")
