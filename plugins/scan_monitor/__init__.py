"""Finds the nearest obstacle of each scan and reports it in a fixed frame, through TF."""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Input, Output, Plugin
from sojourn.core.tf_buffer import TransformError
from sojourn.schemas import Header, LaserScan, Pose, PoseStamped, Vector3


class ScanMonitor(Plugin):
    """Publishes the nearest return of each scan in a fixed frame (default odom) and warns when close."""

    class Params(BaseModel):
        target_frame: str = Field("odom", description="frame the nearest point is reported in")
        warn_below_m: float = Field(0.5, gt=0, description="a return closer than this is logged as a warning")
        tf_timeout_s: float = Field(0.2, ge=0, description="how long to wait for the scan's transform")

    inputs = {"scan": Input(LaserScan, queue=1)}  # only the newest scan matters
    outputs = {"nearest": Output(PoseStamped)}

    def on_start(self) -> None:
        self.seen = self.without_tf = 0
        self.closest = np.inf
        self.every(2.0, self.report)

    def on_scan(self, scan: LaserScan) -> None:
        self.seen += 1
        points = scan.points()
        if len(points) == 0:
            return
        i = int(np.argmin(np.hypot(points[:, 0], points[:, 1])))
        dist = float(np.hypot(*points[i]))
        self.closest = min(self.closest, dist)
        try:
            to_target = self.tf.lookup(self.params.target_frame, scan.header.frame_id, scan.header.stamp,
                                       timeout_s=self.params.tf_timeout_s)
        except TransformError as e:
            self.without_tf += 1
            if self.without_tf == 1:
                self.log.warning("no transform for scan at %d: %s", scan.header.stamp, e)
            return
        x, y, z = to_target.apply(np.array([points[i, 0], points[i, 1], 0.0]))
        self.publish("nearest", PoseStamped(header=Header(stamp=scan.header.stamp, frame_id=self.params.target_frame),
                                            pose=Pose(position=Vector3(x=x, y=y, z=z))))
        if dist < self.params.warn_below_m:
            self.log.warning("obstacle %.2f m away at (%.2f, %.2f) in %s", dist, x, y, self.params.target_frame)

    def report(self) -> None:
        if self.seen:
            self.log.info("%d scans, closest return %.2f m, %d without transform", self.seen, self.closest, self.without_tf)
