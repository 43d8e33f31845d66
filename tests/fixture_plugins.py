"""Small plugins the tests launch as real processes (`plugin: fixture_plugins:Name`)."""

from __future__ import annotations

import os
import sys
import time

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Input, Output, Plugin
from sojourn.plugins.sojourner import DriveCommand
from sojourn.schemas import (
    Header, LaserScan, OccupancyGrid, Odometry, Pose, PoseStamped, Quaternion, TwistStamped, Vector3,
)
from sojourn.schemas.nav import PoseWithCovariance


class Relay(Plugin):
    """Republishes each scan on `out` and counts them."""

    inputs = {"scan": Input(LaserScan, queue=100)}
    outputs = {"out": Output(LaserScan)}

    def on_scan(self, msg: LaserScan) -> None:
        self.publish("out", msg)


class SlowSink(Plugin):
    """Takes `delay_s` per message: its keep-last queue must drop the oldest."""

    class Params(BaseModel):
        delay_s: float = 0.05
        queue: int = 2

    inputs = {"scan": Input(LaserScan, queue=2)}

    def on_scan(self, msg: LaserScan) -> None:
        time.sleep(self.params.delay_s)


class SlowByteSink(SlowSink):
    """A SlowSink whose queue is deep in messages but holds only ~4 kB of payload."""

    inputs = {"scan": Input(LaserScan, queue=1000, queue_bytes=4000)}


class Crasher(Plugin):
    """Exits with `code` (or raises, with code -1) after `after_s` seconds; with `once_marker`,
    only when that file does not exist yet (it creates it), so a respawned one stays up."""

    class Params(BaseModel):
        after_s: float = 0.3
        code: int = 3
        once_marker: str = ""

    def on_start(self) -> None:
        self.t0 = time.monotonic()
        if self.params.once_marker:
            if os.path.exists(self.params.once_marker):
                return
            open(self.params.once_marker, "w").close()
        self.every(0.05, self.check)

    def check(self) -> None:
        if time.monotonic() - self.t0 >= self.params.after_s:
            if self.params.code < 0:
                raise RuntimeError("deliberate crash")
            sys.stdout.flush()
            os._exit(self.params.code)


class Ticker(Plugin):
    """Publishes a PoseStamped stamped with the run's clock every `period_s`."""

    class Params(BaseModel):
        period_s: float = Field(0.1, gt=0)

    outputs = {"tick": Output(PoseStamped)}

    def on_start(self) -> None:
        self.every(self.params.period_s, lambda: self.publish("tick", PoseStamped(header=Header(stamp=self.now()))))


class Stubborn(Plugin):
    """Ignores SIGINT and SIGTERM: the launcher has to escalate to SIGKILL."""

    def on_start(self) -> None:
        import signal
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


class Logger(Plugin):
    """Logs one info line per period (its records also go to the `log` key)."""

    def on_start(self) -> None:
        self.n = 0
        self.every(0.1, self.tick)

    def tick(self) -> None:
        self.n += 1
        self.log.info("tick %d", self.n)


class ThreadReport(Plugin):
    """Logs the thread counts its compute libraries took (OpenCV's as the library reports it)."""

    def on_start(self) -> None:
        import os

        import cv2
        names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OPENCV_FOR_THREADS_NUM")
        self.log.info("threads %s opencv=%d", " ".join(f"{k}={os.environ.get(k)}" for k in names),
                      cv2.getNumThreads())


__all__ = ["Crasher", "Logger", "Relay", "SlowSink", "Stubborn", "ThreadReport", "Ticker"]


class SlowSampler(Plugin):
    """A lockstep member that takes `delay_s` of wall time per sample (every `period_s` of sim
    time) and publishes the sample's stamp on `sample`; with `die_at_s` > 0 the process ends
    (status 3) at its first sample at or after that sim time."""

    class Params(BaseModel):
        period_s: float = Field(0.25, gt=0)
        delay_s: float = Field(0.2, ge=0)
        die_at_s: float = 0.0

    outputs = {"sample": Output(PoseStamped)}

    def on_start(self) -> None:
        from sojourn.core.lockstep import SampleSchedule
        self.schedule = SampleSchedule(self, self.params.period_s, self.sample)

    def sample(self, stamp: int) -> None:
        if 0 < self.params.die_at_s <= stamp / 1e9:
            sys.stdout.flush()
            os._exit(3)
        time.sleep(self.params.delay_s)
        self.publish("sample", PoseStamped(header=Header(stamp=stamp)))


class LockstepDriver(Plugin):
    """A commanding lockstep member that drives every wheel at `wheel_velocity` (rad/s, no steering)
    from each of its times: an open-loop drive that is the same in every run, however loaded the
    machine (the simulator holds each time until the command stamped with it has come)."""

    class Params(BaseModel):
        period_s: float = Field(0.1, gt=0)
        wheel_velocity: float = 3.0

    outputs = {"drive": Output(DriveCommand)}

    def on_start(self) -> None:
        from sojourn.core.lockstep import SampleSchedule
        self.schedule = SampleSchedule(self, self.params.period_s, self.drive, commands=True, resend=self.drive)

    def drive(self, stamp: int) -> None:
        self.publish("drive", DriveCommand(header=Header(stamp=stamp), wheel_velocity=np.full(6, self.params.wheel_velocity),
                                           steering_angle=np.zeros(4)))


def rock_field_grid(geometry, rocks=(), walls=()):
    """The hazard map's HazardGrid as its depth camera would leave it over flat ground seen from close
    by, with round rocks (x, y, radius) and walls of rock (segments x0, y0, x1, y1, 0.2 m thick),
    0.3 m tall."""
    from sojourn.plugins.hazard_map.grid import CostConfig, HazardGrid
    grid = HazardGrid(geometry, CostConfig())
    for name in ("height", "step", "slope", "roughness"):
        grid.layers[name][:] = 0.0
    grid.layers["range_m"][:] = 1.0
    rows, cols = np.mgrid[0:geometry.height, 0:geometry.width]
    x, y = geometry.to_point(rows, cols)
    for cx, cy, r in rocks:
        grid.layers["height"][np.hypot(x - cx, y - cy) <= r] = 0.3
    for x0, y0, x1, y1 in walls:
        t = np.clip(((x - x0) * (x1 - x0) + (y - y0) * (y1 - y0)) / ((x1 - x0) ** 2 + (y1 - y0) ** 2), 0, 1)
        grid.layers["height"][np.hypot(x - x0 - t * (x1 - x0), y - y0 - t * (y1 - y0)) <= 0.1] = 0.3
    return grid


class FlatRover(Plugin):
    """A planar rover for the navigator's tests, on the wall clock: it integrates cmd_vel (v, ω) as
    a unicycle and publishes odom → base_link (Odometry on `odom` and TF) under a fixed map → odom,
    the cost map the hazard map's own HazardGrid makes of round rocks (`rocks`: x, y, radius), and a
    LiDAR scan of them from base_link. `ghosts` are rocks only the scan sees (for the safety stop)."""

    class Params(BaseModel):
        rate_hz: float = 20.0
        rocks: list[tuple[float, float, float]] = Field(default_factory=list)
        ghosts: list[tuple[float, float, float]] = Field(default_factory=list)
        map_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
        jump_after_m: float = 0.0          # > 0: map → odom jumps by `jump` once the rover has driven this far
        jump: tuple[float, float, float] = (0.0, 0.0, 0.0)
        publish_costmap: bool = True
        publish_odom: bool = True
        size_m: float = 24.0

    inputs = {"cmd_vel": Input(TwistStamped, queue=1)}
    outputs = {"odom": Output(Odometry), "costmap": Output(OccupancyGrid), "scan": Output(LaserScan)}

    def on_start(self) -> None:
        import math
        from sojourn.core.tf import to_msg
        from sojourn.core.transforms import RigidTransform
        from sojourn.plugins.navigation.costmap import GridGeometry
        self.math, self.to_msg, self.RT = math, to_msg, RigidTransform
        self.x = self.y = self.yaw = 0.0
        self.v = self.w = 0.0
        grid = rock_field_grid(GridGeometry.centred(0, 0, self.params.size_m, 0.1), self.params.rocks)
        self.grid, self.costs = grid, grid.costs()
        self.driven = 0.0
        self.bearings = np.linspace(-math.pi / 2, math.pi / 2, 361)
        self.last = time.monotonic()
        self.every(1.0 / self.params.rate_hz, self.step)
        self.every(0.1, self.scan)
        self.every(0.5, self.publish_costmap)

    def on_cmd_vel(self, msg: TwistStamped) -> None:
        self.v, self.w = msg.twist.linear.x, msg.twist.angular.z

    def step(self) -> None:
        math = self.math
        now = time.monotonic()
        dt, self.last = now - self.last, now
        self.driven += abs(self.v) * dt
        self.x += self.v * math.cos(self.yaw) * dt
        self.y += self.v * math.sin(self.yaw) * dt
        self.yaw += self.w * dt
        if not self.params.publish_odom:
            return
        stamp = self.now()
        pose = Pose(position=Vector3(x=self.x, y=self.y), orientation=Quaternion.from_yaw(self.yaw))
        self.send_transforms([self.to_msg("odom", "base_link", stamp, self.RT.from_pose2d(self.x, self.y, self.yaw)),
                              self.to_msg("map", "odom", stamp, self._map_from_odom())])
        self.publish("odom", Odometry(header=Header(stamp=stamp, frame_id="odom"), child_frame_id="base_link",
                                      pose=PoseWithCovariance(pose=pose)))

    def _map_from_odom(self):
        # As a SLAM would have it: a correction on TF, which a loop closure can make jump.
        ox, oy, oyaw = self.params.map_offset
        offset = self.RT.from_pose2d(ox, oy, oyaw)
        if self.params.jump_after_m and self.driven > self.params.jump_after_m:
            offset = self.RT.from_pose2d(*self.params.jump) @ offset
        return offset

    def _world_pose(self):
        # The rocks stay where they are: the world is the map before any jump.
        ox, oy, oyaw = self.params.map_offset
        return self.RT.from_pose2d(ox, oy, oyaw) @ self.RT.from_pose2d(self.x, self.y, self.yaw)

    def scan(self) -> None:
        pose = self._world_pose()
        x, y, yaw = pose.translation[0], pose.translation[1], pose.yaw
        ranges = np.full(len(self.bearings), np.inf)
        d = np.column_stack([np.cos(self.bearings + yaw), np.sin(self.bearings + yaw)])
        for cx, cy, r in [*self.params.rocks, *self.params.ghosts]:
            # Ray-circle intersection: |p + t·d - c| = r.
            f = np.array([x - cx, y - cy])
            b = d @ f
            disc = b * b - (f @ f - r * r)
            t = -b - np.sqrt(np.maximum(disc, 0))
            hit = (disc >= 0) & (t > 0)
            ranges = np.where(hit, np.minimum(ranges, t), ranges)
        ranges[ranges > 10.0] = np.inf
        self.publish("scan", LaserScan(header=Header(stamp=self.now(), frame_id="base_link"),
                                       angle_min=float(self.bearings[0]), angle_max=float(self.bearings[-1]),
                                       angle_increment=float(self.bearings[1] - self.bearings[0]), range_min=0.05,
                                       range_max=10.0, ranges=ranges.astype(np.float32)))

    def publish_costmap(self) -> None:
        if self.params.publish_costmap:
            from sojourn.plugins.navigation.costmap import to_occupancy
            self.publish("costmap", to_occupancy(self.costs, self.grid.geometry, Header(stamp=self.now(), frame_id="map")))
