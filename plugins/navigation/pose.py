"""The rover's estimated pose as the navigation plugins read it: ``map → frame`` on TF at a stamp.

REP-105's tree puts the SLAM's correction (map → odom, one per matched scan) above the odometry
(odom → base_link, at its own rate). At a stamp the SLAM has not matched yet, the correction is
waited for up to ``timeout_s`` (0 by default: the SLAM may need data from after the stamp, such as
the visual odometry's next pair, which a lockstep simulator held at the stamp never makes), then
the latest correction is composed with the odometry of the stamp, as a tf2 user would with
``lookupTransform(map, odom, latest) · lookupTransform(odom, base_link, stamp)``. Nothing here
reads the simulator's ground truth; ``forbidden`` names the frames that must never be used.
"""

from __future__ import annotations

from sojourn.core.tf_buffer import TransformError
from sojourn.core.transforms import RigidTransform

#: Frames the navigation must never look up: the simulator's ground truth.
FORBIDDEN_FRAMES = ("base_link_truth",)


class EstimatedPose:
    def __init__(self, tf, map_frame: str = "map", base_frame: str = "base_link", timeout_s: float = 0.0,
                 odom_timeout_s: float = 0.2):
        for frame in (map_frame, base_frame):
            if frame in FORBIDDEN_FRAMES or frame == "world":
                raise ValueError(f"the navigation runs on the rover's own estimate: frame {frame!r} is the "
                                 "simulator's ground truth")
        self.tf, self.map_frame, self.base_frame, self.timeout_s = tf, map_frame, base_frame, timeout_s
        self.odom_timeout_s = odom_timeout_s
        self.fallbacks = 0     # lookups that took the latest correction instead of the stamp's

    def at(self, stamp: int, frame: str | None = None, wait: bool = True) -> RigidTransform:
        """map ← ``frame`` (default base_frame) at ``stamp``; raises TransformError when the tree
        has no path yet."""
        frame = frame or self.base_frame
        try:
            return self.tf.lookup(self.map_frame, frame, stamp, timeout_s=self.timeout_s if wait else 0.0)
        except TransformError:
            buffer = self.tf.buffer
            odom = buffer.parent_of(self.base_frame)       # raises while base_frame is unknown
            if odom is None or odom == self.map_frame:
                raise
            correction = buffer.lookup(self.map_frame, odom, 0)     # the latest: the SLAM lags
            # The odometry of the stamp is on its way (its Odometry message may have come first).
            pose = correction @ self.tf.lookup(odom, frame, stamp, timeout_s=self.odom_timeout_s if wait else 0.0)
            self.fallbacks += 1
            return pose
