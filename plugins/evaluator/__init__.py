"""Evaluation against the ground truth (thesis Chapter 7): the live ``evaluator`` plugin, its
``sojourn/PositionErrorStats`` message, and the offline API others call::

    from sojourn.plugins.evaluator import Trajectory, evaluate, table
    truth = Trajectory.from_mcap("run.mcap", "rover/ground_truth")
    report = evaluate(truth, Trajectory.from_mcap("run.mcap", "rover/odom"))
    report.norm.mean, report.norm.std, report.ate.rmse      # eq. 7.1, eq. 7.2, aligned ATE

Definitions in :mod:`sojourn.plugins.evaluator.metrics` and docs/evaluation.md. This module is
imported by every process that meets the message type, so it imports nothing heavy.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, Field

from sojourn.core.message import Message
from sojourn.core.plugin import Input, Output, Plugin
from sojourn.plugins.evaluator.metrics import Report, Stats, evaluate, table
from sojourn.plugins.evaluator.running import RunningError
from sojourn.plugins.evaluator.trajectory import Trajectory, TrajectoryError, read_mcap
from sojourn.schemas import Header, Odometry, Pose, PoseStamped

__all__ = ["Evaluator", "PositionErrorStats", "Report", "RunningError", "Stats", "Trajectory", "TrajectoryError",
           "evaluate", "read_mcap", "table"]


class PositionErrorStats(Message):
    """Running position error of an estimate against the ground truth, P_err = GT − P in the
    frame of the truth's first pose (no fitting), over every estimate sample so far: the
    arithmetic mean (thesis eq. 7.1) and standard deviation with 1/n (eq. 7.2) of P_err,x,
    P_err,y and ‖P_err‖ = sqrt(P_errx² + P_erry²), in metres (all 0 while ``count`` is 0)."""

    __type_name__ = "sojourn/PositionErrorStats"
    header: Header = Field(default_factory=Header, description="stamp of the newest sample counted")
    count: int = Field(0, ge=0, description="estimate samples paired with the truth")
    skipped: int = Field(0, ge=0, description="estimate samples outside the truth's time span or window")
    mean_x: float = 0.0
    mean_y: float = 0.0
    mean_norm: float = 0.0
    std_x: float = 0.0
    std_y: float = 0.0
    std_norm: float = 0.0
    max_norm: float = 0.0
    last_x: float = Field(0.0, description="P_err,x of the newest sample")
    last_y: float = Field(0.0, description="P_err,y of the newest sample")
    last_norm: float = Field(0.0, description="‖P_err‖ of the newest sample")


class Evaluator(Plugin):
    """Running position error of an odometry or SLAM pose against the ground truth (thesis eqs. 7.1, 7.2)."""

    class Params(BaseModel):
        rate_hz: float = Field(1.0, gt=0, le=50, description="most statistics published per second (run clock)")
        truth_window_s: float = Field(30.0, gt=0, description="ground truth kept for estimates that arrive late, s")
        max_pending: int = Field(2000, ge=1, description="estimates kept waiting for the truth to pass their stamp")
        frame_id: str = Field("start", description="frame_id of the statistics: the truth's first pose")

    # Every sample counts, so none may be dropped while the handler is busy.
    inputs = {"truth": Input(Odometry, key="ground_truth", queue=500),
              "estimate": Input(Odometry, key="odom", queue=500),
              "estimate_pose": Input(PoseStamped, key="estimate_pose", queue=500)}
    outputs = {"stats": Output(PositionErrorStats, key="evaluation")}

    def on_start(self) -> None:
        p = self.params
        self.error = RunningError(p.truth_window_s, p.max_pending)
        self.published = 0
        self.warned: set[str] = set()
        self.every(1.0 / p.rate_hz, self.report)

    def _pose(self, what: str, stamp: int, pose: Pose) -> tuple[int, Pose] | None:
        values = (pose.position.x, pose.position.y, pose.orientation.z, pose.orientation.w)
        if stamp > 0 and all(math.isfinite(v) for v in values):
            return stamp, pose
        if what not in self.warned:
            self.warned.add(what)
            self.log.warning("ignoring %s samples without a stamp or with non-finite poses (said once)", what)
        return None

    def on_truth(self, msg: Odometry) -> None:
        got = self._pose("truth", msg.header.stamp, msg.pose.pose)
        if got is None:
            return
        stamp, pose = got
        if not self.error.add_truth(stamp, pose.position.x, pose.position.y, pose.orientation.yaw()) \
                and "truth order" not in self.warned:
            self.warned.add("truth order")
            self.log.warning("ignoring ground truth whose stamp is not after the previous one (said once)")

    def on_estimate(self, msg: Odometry) -> None:
        self._estimate(msg.header.stamp, msg.pose.pose)

    def on_estimate_pose(self, msg: PoseStamped) -> None:
        self._estimate(msg.header.stamp, msg.pose)

    def _estimate(self, stamp: int, pose: Pose) -> None:
        got = self._pose("estimate", stamp, pose)
        if got is not None:
            self.error.add_estimate(got[0], pose.position.x, pose.position.y)

    def stats(self) -> PositionErrorStats:
        e = self.error
        if not e.count:
            return PositionErrorStats(header=Header(frame_id=self.params.frame_id), skipped=e.skipped)
        return PositionErrorStats(
            header=Header(stamp=e.last_stamp, frame_id=self.params.frame_id), count=e.count, skipped=e.skipped,
            mean_x=e.x.mean, mean_y=e.y.mean, mean_norm=e.norm.mean, std_x=e.x.std, std_y=e.y.std,
            std_norm=e.norm.std, max_norm=e.max_norm, last_x=e.last[0], last_y=e.last[1],
            last_norm=math.hypot(*e.last))

    def report(self) -> None:
        if self.error.count != self.published:     # only news
            self.published = self.error.count
            self.publish("stats", self.stats())

    def on_stop(self) -> None:
        e = self.error
        if e.count:
            self.log.info("position error over %d samples: mean ‖P_err‖ %.4f m, σ %.4f m, max %.4f m",
                          e.count, e.norm.mean, e.norm.std, e.max_norm)
