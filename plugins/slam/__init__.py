"""2D SLAM with loop closure and pose-graph optimisation (Hess et al. 2016), as a plugin.

Takes a LaserScan (the LiDAR's, or the one ``pointcloud_to_scan`` makes from the depth camera)
and an odometry through TF (``odom_frame`` → ``base_frame`` at each scan's stamp: the wheel
odometer's ``odom``, or the visual odometry's frame), and publishes the map, the rover's pose in
``map``, the trajectory, and REP-105's map → odom transform. Which scan and which odometry is a
matter of the launch file (remap ``scan``, set ``odom_frame``). The algorithm is ``Slam2D``
(slam.py); ``sojourn slam run`` runs the same code on a recording.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Input, Output, Plugin
from sojourn.core.tf import to_msg
from sojourn.core.tf_buffer import TransformError
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.slam.grid import ProbabilityGrid
from sojourn.plugins.slam.pose_graph import between, compose
from sojourn.plugins.slam.scan import Scan
from sojourn.plugins.slam.sources import PoseTrack, planar, planar_pose
from sojourn.plugins.slam.slam import AddResult, Slam2D, SlamConfig
from sojourn.schemas import Header, LaserScan, Odometry, OccupancyGrid, Path, Pose, PoseStamped, Quaternion, Vector3
from sojourn.schemas.nav import MapMetaData, PoseWithCovariance

__all__ = ["Slam", "Slam2D", "SlamConfig", "occupancy_grid"]


def pose_msg(p: np.ndarray) -> Pose:
    return Pose(position=Vector3(x=float(p[0]), y=float(p[1])), orientation=Quaternion.from_yaw(float(p[2])))


def occupancy_grid(grid: ProbabilityGrid, header: Header, occupied_threshold: float | None = None) -> OccupancyGrid:
    """A grid as ROS's OccupancyGrid: probabilities in percent (-1 unknown), or, with a threshold,
    the binary map of the thesis's §6.6 (100 above it, 0 elsewhere, unknown included)."""
    data = grid.to_occupancy()
    if occupied_threshold is not None:
        data = np.where(data > occupied_threshold * 100, 100, 0).astype(np.int8)
    h, w = data.shape
    info = MapMetaData(resolution=grid.res, width=w, height=h,
                       origin=Pose(position=Vector3(x=float(grid.origin[0]), y=float(grid.origin[1]))))
    return OccupancyGrid(header=header, info=info, data=data)


class Slam(Plugin):
    """2D SLAM (scan matching, submaps, gtsam pose graph, loop closure): map, pose, map → odom."""

    class Params(BaseModel):
        slam: SlamConfig = Field(default_factory=SlamConfig, description="the algorithm's settings (slam.py)")
        map_frame: str = "map"
        odometry: Literal["tf", "topic"] = Field("tf", description="where the odometry prior comes from: TF "
                                                 "(odom_frame → base_frame at each scan's stamp) or the `odom` "
                                                 "input (Odometry messages, interpolated at the scan's stamp)")
        odom_frame: str = Field("odom", description="frame of the odometry prior: `odom` (wheels) or the "
                                "visual odometry's")
        odom_wait_s: float = Field(2.0, ge=0, description="topic odometry: a scan waits up to this long (its "
                               "own clock) for odometry past its stamp, then goes in without (a gap)")
        base_frame: str = "base_link"
        publish_tf: bool = Field(True, description="broadcast map → odom_frame (or → tf_odom_frame)")
        tf_odom_frame: str = Field("", description="the frame that map → odom goes to on TF, REP-105's odom (the "
                                   "parent of base_frame there); empty: odom_frame. Set it when the prior is "
                                   "another estimator's topic (visual odometry) while the wheels own odom on TF")
        map_period_s: float = Field(2.0, ge=0, description="wall seconds between map publications at least "
                                    "(a map goes out only after a scan was added)")
        occupied_threshold: float = Field(0.65, gt=0, lt=1, description="P(occupied) above which map_binary "
                                          "marks a cell occupied")
        save_to: str = Field("", description="a folder: on stop, the map (map.pgm + map.yaml, map_server "
                             "format; map.png) and the trajectory (trajectory.tum) go there")
        tf_timeout_s: float = Field(0.2, ge=0, description="wall time to wait for the odometry at a scan's stamp")

    # A scan arriving while the last one is matched waits; beyond two the oldest go (logged).
    inputs = {"scan": Input(LaserScan, queue=2), "odom": Input(Odometry, queue=200)}
    outputs = {"map": Output(OccupancyGrid), "map_binary": Output(OccupancyGrid),
               "pose": Output(Odometry), "path": Output(Path)}

    def on_start(self) -> None:
        self.slam = Slam2D(self.params.slam)
        self.mounts: dict[str, np.ndarray] = {}
        self.last_map_wall = -math.inf
        self.warned_gap = self.warned_tf_odom = False
        self.odom_samples: deque = deque(maxlen=5000)      # (stamp, x, y, θ) of the odom input
        self.waiting: deque = deque(maxlen=50)             # scans waiting for the odometry to pass them
        self.waiting_dropped = 0

    def on_stop(self) -> None:
        self.drain(force_before=2 ** 63 - 1)
        self.slam.finish()
        if self.params.save_to and self.slam.nodes:
            from pathlib import Path

            from sojourn.plugins.slam.offline import write_outputs

            write_outputs(self.slam, Path(self.params.save_to))
            s = self.slam.stats
            self.log.info("saved the map and trajectory to %s: %d scans added, %d loop closures",
                          self.params.save_to, s.scans_added, s.loop_closures)

    def on_odom(self, msg: Odometry) -> None:
        if self.params.odometry != "topic":
            return
        stamp = msg.header.stamp or self.now()
        if self.odom_samples and stamp <= self.odom_samples[-1][0]:
            return                                         # out of order or repeated: ignored
        self.odom_samples.append((stamp, *planar_pose(msg)))
        self.drain()

    def drain(self, force_before: int | None = None) -> None:
        """Process the waiting scans the odometry has passed (or that waited too long)."""
        newest = self.odom_samples[-1][0] if self.odom_samples else -1
        while self.waiting and (self.waiting[0][0] <= newest or
                                (force_before is not None and self.waiting[0][0] < force_before)):
            self.process(*self.waiting.popleft())

    def on_scan(self, msg: LaserScan) -> None:
        p = self.params
        stamp = msg.header.stamp or self.now()
        mount = self.mount(msg.header.frame_id or p.base_frame)
        if mount is None:
            return
        scan = Scan.from_ranges(msg.ranges, msg.bearings(), p.slam.scan, mount, msg.range_min, msg.range_max)
        if p.odometry == "tf":
            self.process(stamp, scan)
            return
        if len(self.waiting) == self.waiting.maxlen:
            self.waiting_dropped += 1
            if self.waiting_dropped in (1, 10, 100) or self.waiting_dropped % 1000 == 0:
                self.log.warning("%d scans dropped unmatched: the odometry lags more than %d scans behind",
                                 self.waiting_dropped, self.waiting.maxlen)
        self.waiting.append((stamp, scan))
        self.drain(force_before=stamp - int(p.odom_wait_s * 1e9))

    def process(self, stamp: int, scan: Scan) -> None:
        odom = self.odometry(stamp)
        result = self.slam.add_scan(stamp, scan, odom)
        self.send(stamp, odom, result)

    def mount(self, frame: str) -> np.ndarray | None:
        """The scanner's planar pose in base_frame (static: looked up once per frame)."""
        if frame not in self.mounts:
            p = self.params
            try:
                self.mounts[frame] = planar(self.tf.lookup(p.base_frame, frame, 0, timeout_s=p.tf_timeout_s))
            except TransformError as e:
                self.log.warning("dropping a scan: no transform %s → %s yet: %s", p.base_frame, frame, e)
                return None
        return self.mounts[frame]

    def odometry(self, stamp: int) -> np.ndarray | None:
        p = self.params
        try:
            if p.odometry == "topic":
                pose = self.odometry_from_topic(stamp)
            else:
                pose = planar(self.tf.lookup(p.odom_frame, p.base_frame, stamp, timeout_s=p.tf_timeout_s))
        except (TransformError, LookupError) as e:
            if not self.warned_gap:
                self.log.warning("no odometry at a scan's stamp: matching alone places the rover until it "
                                 "returns (said once): %s", e)
                self.warned_gap = True
            return None
        self.warned_gap = False
        return pose

    def map_to_tf_odom(self, stamp: int, pose: np.ndarray) -> np.ndarray | None:
        p = self.params
        try:
            odom_base = planar(self.tf.lookup(p.tf_odom_frame, p.base_frame, stamp, timeout_s=p.tf_timeout_s))
        except TransformError as e:
            if not self.warned_tf_odom:
                self.log.warning("no %s → %s on TF at a scan's stamp: map → %s not sent until there is (said "
                                 "once): %s", p.tf_odom_frame, p.base_frame, p.tf_odom_frame, e)
                self.warned_tf_odom = True
            return None
        return compose(pose, between(odom_base, np.zeros(3)))

    def odometry_from_topic(self, stamp: int) -> np.ndarray:
        rows = np.array(self.odom_samples).reshape(-1, 4)
        pose = PoseTrack(rows[:, 0].astype(np.int64), rows[:, 1:], max_gap_s=1e6).at(stamp)  # any gap: as the stream has it
        if pose is None:
            raise LookupError(f"the odom input has no samples around {stamp * 1e-9:.3f} s")
        return pose

    def send(self, stamp: int, odom: np.ndarray | None, result: AddResult) -> None:
        p = self.params
        header = Header(stamp=stamp, frame_id=p.map_frame)
        cov = np.zeros((6, 6))
        cov[np.ix_([0, 1, 5], [0, 1, 5])] = self.slam.graph.marginal_covariance(len(self.slam.nodes) - 1)
        self.publish("pose", Odometry(header=header, child_frame_id=p.base_frame,
                                      pose=PoseWithCovariance(pose=pose_msg(result.pose), covariance=cov)))
        if p.publish_tf and odom is not None:
            correction, frame = self.slam.map_to_odom(odom), p.odom_frame
            if p.tf_odom_frame and p.tf_odom_frame != p.odom_frame:
                # map → odom is the map pose of base_frame composed with base_frame → odom on TF.
                frame, correction = p.tf_odom_frame, self.map_to_tf_odom(stamp, result.pose)
            if correction is not None:
                self.send_transforms([to_msg(p.map_frame, frame, stamp, RigidTransform.from_pose2d(*correction))])
        if not result.added:
            return
        if result.loop_closures:
            self.log.info("loop closed (%d) at scan %d; %d closures in all", result.loop_closures,
                          len(self.slam.nodes) - 1, len(self.slam.graph.loops))
        stamps, poses = self.slam.trajectory()
        self.publish("path", Path(header=header, poses=[
            PoseStamped(header=Header(stamp=int(s), frame_id=p.map_frame), pose=pose_msg(q))
            for s, q in zip(stamps, poses)]))
        if time.monotonic() - self.last_map_wall >= p.map_period_s:
            self.last_map_wall = time.monotonic()
            grid = self.slam.build_map()
            self.publish("map", occupancy_grid(grid, header))
            self.publish("map_binary", occupancy_grid(grid, header, p.occupied_threshold))
