"""Odometry whose heading comes from one source and whose distance from another.

A rover's wheels slip (Sojourner's, and ours, by a few %), so wheel odometry's distance runs long;
its gyro heading holds to a fraction of a degree. Stereo visual odometry measures the distance
driven from the ground's texture, slip or not (the Mars Exploration Rovers' reason to carry it),
but turns its heading by the small errors of each pair. This node takes the best of each, as
robot_localization is told which state variables to take from which sensor: at each sample of
``translation`` (the visual odometry) the displacement since its previous sample, in its own body
frame (its relative motion alone, so an attitude the visual odometry has lost — a pose rolled over
by a bad pair — does not turn it), levelled by ``heading``'s roll and pitch (the accelerometer's,
where the gyro odometry publishes them; none: level) and turned by its yaw at that previous sample,
is added; the heading is ``heading``'s. Where ``translation`` goes silent for longer than
``max_gap_s`` (the camera stopped, a pair failed), ``heading``'s own displacement over the gap is
used instead, and that is said. So is it for a sample whose position variance (x + y) grew by more
than ``coasting_variance_m2`` since the one before: a visual odometry that rejected the pair
carries its pose on at the last good velocity and says so by its covariance, and that is no
measurement — had the rover just stopped or begun to turn on the spot, the coasting would be
phantom distance.

The output (``odom``, frame ``odom_frame``, default ``fused_odom``) is published at the
translation's stamps, once ``heading`` covers them: the SLAM's prior (``odometry: topic``).
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from collections import deque

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Input, Output, Plugin
from sojourn.core.transforms import matrix_from_quat, rpy_from_quat
from sojourn.schemas import Header, Odometry, Pose, Quaternion, Vector3
from sojourn.schemas.nav import PoseWithCovariance

Planar = tuple[int, float, float, float]   # stamp [ns], x, y, yaw


def planar(msg: Odometry) -> Planar:
    p = msg.pose.pose
    return msg.header.stamp, p.position.x, p.position.y, p.orientation.yaw()


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def tilt(msg: Odometry) -> tuple[float, float]:
    """(roll, pitch) of an odometry's orientation, rad."""
    q = msg.pose.pose.orientation
    roll, pitch, _ = rpy_from_quat(np.array([q.x, q.y, q.z, q.w]))
    return roll, pitch


def body_step(a: Odometry, b: Odometry) -> np.ndarray:
    """b's position in a's body frame (3,): the source's own relative motion, whatever its attitude."""
    pa, pb = a.pose.pose, b.pose.pose
    qa = pa.orientation
    d = np.array([pb.position.x - pa.position.x, pb.position.y - pa.position.y, pb.position.z - pa.position.z])
    return matrix_from_quat(np.array([qa.x, qa.y, qa.z, qa.w])).T @ d


def levelled(step: np.ndarray, roll: float, pitch: float) -> tuple[float, float]:
    """A body-frame displacement's horizontal part in the yawed (level) frame: R_y(pitch)·R_x(roll)·step."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    x, y, z = step
    y, z = cr * y - sr * z, sr * y + cr * z
    return cp * x + sp * z, y


def _forward_left(a: Planar, b: Planar) -> tuple[float, float]:
    """b's position in a's planar frame (forward, left)."""
    c, s = math.cos(a[3]), math.sin(a[3])
    dx, dy = b[1] - a[1], b[2] - a[2]
    return c * dx + s * dy, -s * dx + c * dy


class HeadingHistory:
    """The heading source's planar poses (and roll, pitch) over the last ``keep_ns``, by stamp."""

    def __init__(self, keep_ns: int):
        self.keep_ns = keep_ns
        self.stamps: deque[int] = deque()
        self.poses: deque[Planar] = deque()
        self.tilts: deque[tuple[float, float]] = deque()

    def add(self, pose: Planar, tilt: tuple[float, float] = (0.0, 0.0)) -> bool:
        if self.stamps and pose[0] <= self.stamps[-1]:
            return False    # out of order or repeated: the history stays monotone
        self.stamps.append(pose[0])
        self.poses.append(pose)
        self.tilts.append(tilt)
        while self.stamps and self.stamps[0] < pose[0] - self.keep_ns:
            self.stamps.popleft()
            self.poses.popleft()
            self.tilts.popleft()
        return True

    def tilt_at(self, stamp: int) -> tuple[float, float]:
        """(roll, pitch) of the last sample at or before ``stamp`` (the first sample's before it)."""
        return self.tilts[max(0, bisect_right(self.stamps, stamp) - 1)]

    def covers(self, stamp: int) -> bool:
        return bool(self.stamps) and self.stamps[0] <= stamp <= self.stamps[-1]

    def at(self, stamp: int) -> Planar:
        """The pose at ``stamp`` (inside the history), interpolated linearly (yaw on the circle)."""
        i = bisect_left(self.stamps, stamp)
        b = self.poses[i]
        if b[0] == stamp or i == 0:
            return b
        a = self.poses[i - 1]
        f = (stamp - a[0]) / (b[0] - a[0])
        return (stamp, a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]), _wrap(a[3] + f * _wrap(b[3] - a[3])))


class HeadingDistanceFusion:
    """The fused planar track: ``step(translation_pose)`` once the heading covers its stamp."""

    def __init__(self, history: HeadingHistory, max_gap_ns: int):
        self.history, self.max_gap_ns = history, max_gap_ns
        self.last: Planar | None = None       # the previous translation sample
        self.pose: Planar | None = None       # the fused pose at it
        self.gaps = 0
        self.coasted = 0      # samples whose motion was not measured

    def step(self, sample: Planar, measured: bool = True, motion: tuple[int, np.ndarray] | None = None) -> Planar:
        """The fused pose at ``sample``; ``measured=False``: the sample's motion is no measurement
        (the translation source coasting), the heading source's displacement stands in.
        ``motion``: (the stamp of the translation source's sample it starts from, its displacement
        since then in its body frame there, 3,: ``body_step``), levelled by the heading's tilt; used
        when it starts from the previous sample taken, else (or without it) the planar poses'
        difference in the earlier sample's yaw."""
        t = sample[0]
        heading = self.history.at(t)
        if self.pose is None:   # starts where the heading source is, so both frames agree at first
            self.pose = heading
        else:
            # The displacement since the previous sample, in a level frame yawed as the source's body there.
            if measured and t - self.last[0] <= self.max_gap_ns:
                if motion is not None and motion[0] == self.last[0]:
                    fx, fy = levelled(motion[1], *self.history.tilt_at(self.last[0]))
                else:
                    fx, fy = _forward_left(self.last, sample)
            else:                # a gap, or coasting: the heading source's own displacement
                a = self.history.at(self.last[0]) if self.history.covers(self.last[0]) else self.history.poses[0]
                fx, fy = _forward_left(a, heading)
                if measured:
                    self.gaps += 1
                else:
                    self.coasted += 1
            t0, x0, y0, yaw = self.pose
            yaw0 = self.history.at(t0)[3] if self.history.covers(t0) else yaw
            c, s = math.cos(yaw0), math.sin(yaw0)
            self.pose = (t, x0 + c * fx - s * fy, y0 + s * fx + c * fy, heading[3])
        self.last = sample
        return self.pose


class OdometryFusion(Plugin):
    """Heading from ``heading`` (e.g. the gyro odometry), distance from ``translation`` (e.g. the
    visual odometry), published as ``odom`` at the translation's stamps."""

    class Params(BaseModel):
        odom_frame: str = Field("fused_odom", description="frame of the fused odometry")
        base_frame: str = Field("base_link", description="its child frame")
        max_gap_s: float = Field(2.0, gt=0, description="a longer silence of `translation` is bridged by "
                                                        "`heading`'s own displacement (four visual-odometry "
                                                        "pairs at 2 Hz)")
        coasting_variance_m2: float = Field(0.0025, gt=0, description="a translation sample whose x + y "
                                            "position variance grew by more than this since the previous one is "
                                            "coasting, not measured (the visual odometry adds 2 × 0.05² m² per "
                                            "rejected pair, an accepted one ~1e-4): bridged like a gap")
        keep_s: float = Field(30.0, gt=0, description="heading history kept, s: how far behind `translation` may lag")
        max_pending: int = Field(50, ge=1, description="translation samples held for the heading at most")

    inputs = {"heading": Input(Odometry, queue=200), "translation": Input(Odometry, queue=50)}
    outputs = {"odom": Output(Odometry)}

    def on_start(self) -> None:
        p = self.params
        self.history = HeadingHistory(int(p.keep_s * 1e9))
        self.fusion = HeadingDistanceFusion(self.history, int(p.max_gap_s * 1e9))
        self.pending: deque[tuple[Planar, bool, tuple[int, np.ndarray] | None]] = deque()
        self.gaps_said = 0
        self.last_variance: float | None = None
        self.last_translation: Odometry | None = None

    def on_heading(self, msg: Odometry) -> None:
        if self.history.add(planar(msg), tilt(msg)):
            self.flush()

    def on_translation(self, msg: Odometry) -> None:
        sample = planar(msg)
        latest = self.pending[-1][0] if self.pending else self.fusion.last
        if latest is not None and sample[0] <= latest[0]:
            self.say("stale", "dropping a translation sample stamped %d, not after the last (%d)", sample[0], latest[0])
            return
        cov = msg.pose.covariance
        variance = float(cov[0, 0] + cov[1, 1])
        measured = self.last_variance is None or variance - self.last_variance <= self.params.coasting_variance_m2
        self.last_variance = variance
        last = self.last_translation
        motion = (last.header.stamp, body_step(last, msg)) if last is not None else None
        self.last_translation = msg
        self.pending.append((sample, measured, motion))
        if len(self.pending) > self.params.max_pending:
            dropped = self.pending.popleft()
            self.say("no_heading", "no heading covers the translation's stamps (the oldest held, %d, dropped): "
                     "is the heading odometry running?", dropped[0][0])
        self.flush()

    def flush(self) -> None:
        while self.pending and self.history.stamps and self.pending[0][0][0] <= self.history.stamps[-1]:
            sample, measured, motion = self.pending.popleft()
            if not self.history.covers(sample[0]):
                self.say("old", "dropping a translation sample older than the heading history (%d)", sample[0])
                continue
            t, x, y, yaw = self.fusion.step(sample, measured, motion)
            if not measured:
                self.say("coasting", "the translation source is coasting (its covariance grew by more than %.4f m²): "
                         "the heading odometry's displacement stands in (%d samples so far)",
                         self.params.coasting_variance_m2, self.fusion.coasted)
            if self.fusion.gaps > self.gaps_said:
                self.gaps_said = self.fusion.gaps
                self.log.warning("translation silent for more than %.1f s before %.3f s: bridged by the heading "
                                 "odometry's own displacement (%d gaps so far)", self.params.max_gap_s, t / 1e9,
                                 self.fusion.gaps)
            self.publish("odom", Odometry(
                header=Header(stamp=t, frame_id=self.params.odom_frame), child_frame_id=self.params.base_frame,
                pose=PoseWithCovariance(pose=Pose(position=Vector3(x=x, y=y), orientation=Quaternion.from_yaw(yaw)))))
