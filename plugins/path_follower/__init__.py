"""Path follower: drives the rover along a waypoint track by pure pursuit (see ``pursuit``).

It steers by the Odometry on its ``pose`` input, by default the simulator's ``ground_truth``;
remap ``pose: odom`` to steer by the wheel odometry's estimate instead (then the track is read in
the odom frame, which starts at the world origin). It commands ``cmd_vel`` (TwistStamped) at every
``k / rate_hz`` of its clock, each from the first pose stamped at or after that time and stamped
with it (nothing before the first pose: no pose, no command), and at the end of the track a zero
velocity ``stop_repeats`` times; then, with ``exit_at_end``, the node exits (status 0), so a
launch file that marks it ``required: true`` ends when the track is done. The track is also
published as a Path on ``path`` at start and every ``path_period_s``, for visualisation.

The command times are a lockstep schedule with the ``command`` role (:mod:`sojourn.core.lockstep`):
a simulator in lockstep stops at each of them until the drive command computed from its state has
come back through the controller, so a closed-loop drive is the same in every run.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, Field

from sojourn.core.lockstep import SampleSchedule
from sojourn.core.plugin import Input, Output, Plugin
from sojourn.plugins.path_follower.pursuit import Command, Track, pursue
from sojourn.plugins.path_follower.track import FIGURE8, load_track
from sojourn.schemas import Header, Odometry, Path, Twist, TwistStamped, Vector3

__all__ = ["Command", "PathFollower", "Track", "load_track", "pursue"]


class PathFollower(Plugin):
    """Follows a waypoint track by pure pursuit: pose (Odometry) in, cmd_vel out; stops at the end."""

    class Params(BaseModel):
        track: str = Field("", description="track file (YAML waypoints); empty: the packaged figure8.yaml")
        laps: int = Field(1, ge=1, description="times round a closed track")
        speed: float = Field(0.05, gt=0, description="forward speed, m/s (the thesis: 0.05)")
        max_turn_rate: float = Field(0.05, gt=0, description="|ω| limit, rad/s (the thesis: 0.05); curves "
                                                             "tighter than speed/max_turn_rate are swung wide")
        lookahead: float = Field(1.0, gt=0, description="pure pursuit lookahead distance along the track, m")
        goal_tolerance: float = Field(0.2, gt=0, description="the end counts as reached within this, m")
        rate_hz: float = Field(10.0, gt=0, description="cmd_vel rate")
        stop_repeats: int = Field(5, ge=1, description="zero Twists sent at the end")
        exit_at_end: bool = Field(True, description="exit once stopped (ends a run where this node is required)")
        path_period_s: float = Field(5.0, gt=0, description="the track is republished on `path` this often")
        frame: str = Field("", description="frame of the published path; empty: the track file's")

    inputs = {"pose": Input(Odometry, key="ground_truth", queue=1)}   # only the newest pose matters
    outputs = {"cmd_vel": Output(TwistStamped), "path": Output(Path)}

    def on_start(self) -> None:
        p = self.params
        points, frame = load_track(p.track or FIGURE8)
        self.track = Track(points).repeated(p.laps)
        self.frame = p.frame or frame
        self.pose: tuple[float, float, float] | None = None
        self.pose_stamp, self.base_frame = -1, ""
        self.due: int | None = None   # a command time whose pose has not come yet
        self.progress = 0.0
        self.done = False
        self.stops_sent = 0
        self.last_report = -1
        self.log.info("following %s (%d waypoints, %.2f m, %d lap%s) at %.3f m/s, |ω| <= %.3f rad/s, "
                      "lookahead %.2f m, pose from %s", p.track or FIGURE8.name, len(self.track.points),
                      self.track.length, p.laps, "" if p.laps == 1 else "s", p.speed, p.max_turn_rate,
                      p.lookahead, self.key("pose"))
        self.publish_path()
        self.every(p.path_period_s, self.publish_path)
        self.last_cmd: TwistStamped | None = None
        self.schedule = SampleSchedule(self, 1.0 / p.rate_hz, self.on_due, commands=True, resend=self.resend)

    def on_pose(self, msg: Odometry) -> None:
        pos, q = msg.pose.pose.position, msg.pose.pose.orientation
        values = (pos.x, pos.y, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(v) for v in values):
            self.log.warning("ignored a non-finite pose")
            return
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        self.pose = (pos.x, pos.y, yaw)
        self.pose_stamp, self.base_frame = msg.header.stamp, msg.child_frame_id
        self._command_when_ready()

    def on_due(self, stamp: int) -> None:
        self.due = stamp   # a newer time replaces one still waiting for its pose
        self._command_when_ready()

    def _command_when_ready(self) -> None:
        # The command for time t is computed from the state of t: wait for a pose that recent. No
        # pose at all: command nothing (the controller keeps the wheels still).
        if self.due is not None and (self.done or self.pose_stamp >= self.due):
            stamp, self.due = self.due, None
            self.tick(stamp)

    def tick(self, stamp: int) -> None:
        if self.done:
            if self.stops_sent < self.params.stop_repeats:
                self.send(0.0, 0.0, stamp)
                self.stops_sent += 1
            elif self.params.exit_at_end:
                self.log.info("track done: exiting")
                self.schedule.close()
                self._rt.request_stop()
            return
        p = self.params
        cmd = pursue(self.track, *self.pose, self.progress, lookahead=p.lookahead, speed=p.speed,
                     max_turn_rate=p.max_turn_rate, goal_tolerance=p.goal_tolerance)
        self.progress = cmd.progress
        if cmd.done:
            self.done = True
            self.log.info("end of the track reached at (%.2f, %.2f): stopping", self.pose[0], self.pose[1])
            self.send(0.0, 0.0, stamp)
            self.stops_sent = 1
            return
        self.send(cmd.v, cmd.omega, stamp)
        tenth = int(10 * self.progress / self.track.length)
        if tenth != self.last_report:
            self.last_report = tenth
            self.log.info("progress %.1f / %.1f m, %.2f m off the track", self.progress, self.track.length,
                          cmd.cross_track)

    def send(self, v: float, omega: float, stamp: int) -> None:
        self.last_cmd = TwistStamped(header=Header(stamp=stamp, frame_id=self.base_frame),
                                     twist=Twist(linear=Vector3(x=v), angular=Vector3(z=omega)))
        self.publish("cmd_vel", self.last_cmd)

    def resend(self, stamp: int) -> None:
        """A simulator in lockstep asks again for the command of ``stamp`` (it did not arrive)."""
        if self.last_cmd is not None and self.last_cmd.header.stamp == stamp:
            self.log.warning("command for t=%.3f s sent again (asked for by the simulator)", stamp / 1e9)
            self.publish("cmd_vel", self.last_cmd)

    def publish_path(self) -> None:
        self.publish("path", Path.from_points(Header(stamp=self.now(), frame_id=self.frame), self.track.points))
