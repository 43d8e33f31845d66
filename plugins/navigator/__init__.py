"""Navigator: takes goals, keeps the planner planning, follows the plan, recovers, and says how it goes.

Goals come as PoseStamped on ``goal`` (from ``sojourn nav goal``, a launch file's ``waypoints``, a
Foxglove panel, any publisher); a goal in another frame is transformed into ``map`` through TF,
one that cannot be, or that is NaN, off the operating ``area`` or further than
``max_goal_distance_m``, is refused with the reason (status ``failed``) and the navigator goes on.
A new goal preempts the active one (``cancelled``, "preempted"); ``cancel`` (NavCancel) stops it.

At every command time (``rate_hz`` of the run's clock, a lockstep *command* schedule like the path
follower's, so a simulator in lockstep waits for each command) it takes the rover's estimated pose
(``map → base_link`` on TF: the SLAM's correction over the odometry; never the ground truth), and:

- with a plan, asks the controller (``controller``: pure pursuit that turns on the spot) for a
  velocity; a LiDAR return inside the corridor ahead of the footprint stops it at once (the safety
  stop reacts to the latest scan, not only to the map) and asks for a new plan;
- at the goal (within the controller's tolerance) turns to the goal's heading and succeeds;
- with no path, no progress for ``stuck_s`` or a safety stop that lasts ``blocked_s``, runs the next
  recovery of ``recoveries`` (clear: replan with the rover's own cells cleared; back_off; turn:
  a quarter turn on the spot; wait), and fails with the last reason after ``max_recoveries``;
- fails at once, rover stopped, for a goal in a hazard, after the goal's timeout, when the map or
  the pose do not come within ``wait_for_map_s``, or when the planner goes silent for
  ``planner_timeout_s`` (it is dead or hung).

The status goes out on ``nav/status`` (NavStatus) at every change and at ``status_hz``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field, model_validator

from sojourn.core.lockstep import SampleSchedule
from sojourn.core.plugin import Input, Output, Plugin
from sojourn.core.tf_buffer import TransformError
from sojourn.plugins.navigation import NavCancel, NavStatus, PlanRequest, PlanResult
from sojourn.plugins.navigation.costmap import GridGeometry, from_occupancy
from sojourn.plugins.navigation.pose import FORBIDDEN_FRAMES, EstimatedPose
from sojourn.plugins.navigator.controller import PursuitConfig, PursuitController
from sojourn.schemas import (
    Header, LaserScan, OccupancyGrid, Odometry, Pose, Pose2D, PoseStamped, Quaternion, Twist, TwistStamped, Vector3,
)

__all__ = ["Navigator", "Waypoint"]

Recovery = Literal["clear", "back_off", "turn", "wait"]


class Waypoint(BaseModel):
    x: float
    y: float
    yaw: float = 0.0


class SafetyConfig(BaseModel):
    """The corridor ahead of the footprint in which a LiDAR return stops the rover at once."""

    front_m: float = Field(0.30, gt=0, description="the footprint's front edge ahead of base_link, m (rover.urdf: "
                           "front wheels' rims at 0.29 m)")
    half_width_m: float = Field(0.25, gt=0, description="half the corridor's width, m (wheels' outer faces at "
                                "0.22 m, and a margin)")
    stop_distance_m: float = Field(0.25, gt=0, description="the corridor reaches this far ahead of the front, m, "
                                   "plus the distance covered in one second at the cruise speed")
    turn_radius_m: float = Field(0.33, gt=0, description="a return nearer than this to base_link stops a turn "
                                 "on the spot too")


class Navigator(Plugin):
    """Goals in, cmd_vel and NavStatus out: plans via the planner, pure pursuit, safety stop, recoveries."""

    class Params(BaseModel):
        map_frame: str = "map"
        base_frame: str = "base_link"
        rate_hz: float = Field(10.0, gt=0, description="commands per second of the run's clock")
        controller: PursuitConfig = Field(default_factory=PursuitConfig)
        safety: SafetyConfig = Field(default_factory=SafetyConfig)
        yaw_tolerance: float = Field(0.25, gt=0, description="at the goal, turn on the spot until within this "
                                     "of the goal's heading, rad; set it above π to ignore the heading")
        timeout_s: float = Field(0.0, ge=0, description="per goal, s of the run's clock; 0: 60 s + 4 × the "
                                 "straight distance at the controller's speed")
        max_goal_distance_m: float = Field(100.0, gt=0, description="goals further from the rover are refused")
        area: tuple[float, float, float, float] | None = Field(None, description="operating area in map "
                                                               "(x_min, y_min, x_max, y_max): goals outside are refused")
        wait_for_map_s: float = Field(20.0, gt=0, description="how long to wait for a pose, a cost map or a first plan")
        planner_timeout_s: float = Field(5.0, gt=0, description="no plan result for this long (run's clock) while "
                                         "a goal is active: the planner is down; stop and fail")
        stuck_s: float = Field(25.0, gt=0, description="no 0.2 m of progress towards the goal in this long: stuck")
        blocked_s: float = Field(4.0, gt=0, description="a safety stop lasting this long starts a recovery")
        recoveries: list[Recovery] = Field(default_factory=lambda: ["clear", "back_off", "turn", "wait"],
                                           description="tried in turn, one per trouble, round again")
        max_recoveries: int = Field(4, ge=0, description="recoveries per goal before it fails")
        back_off_m: float = Field(0.3, gt=0, description="how far the back_off recovery reverses, m")
        jump_m: float = Field(0.15, gt=0, description="the estimate moving this much more than the command "
                              "could in one period is a jump (a loop closure): replan at once")
        status_hz: float = Field(2.0, gt=0, description="status messages per second of the run's clock, "
                                 "whatever the state")
        wait_for_nodes: list[str] = Field(default_factory=list, description="nodes (the planner, the hazard map) "
                                          "that must be up before the navigator joins the command schedule")
        wait_for_nodes_s: float = Field(120.0, gt=0, description="how long to wait for them (wall time)")
        waypoints: list[Waypoint] = Field(default_factory=list, description="goals sent to itself one after "
                                          "another, each once the previous one ends (succeeded or failed)")
        exit_after_waypoints: bool = Field(False, description="exit once the last waypoint ends (a launch file "
                                           "marking the node required then ends the run)")

        @model_validator(mode="after")
        def _sane(self):
            if self.area is not None and not (self.area[0] < self.area[2] and self.area[1] < self.area[3]):
                raise ValueError("area is (x_min, y_min, x_max, y_max) with min < max")
            return self

    inputs = {
        "goal": Input(PoseStamped, queue=10),
        "cancel": Input(NavCancel, key="nav/cancel", queue=10),
        "plan_result": Input(PlanResult, queue=5),
        "scan": Input(LaserScan, queue=1),
        "costmap": Input(OccupancyGrid, queue=1),
        "odom": Input(Odometry, queue=1),        # when the state of a command time has come in
    }
    outputs = {"cmd_vel": Output(TwistStamped), "status": Output(NavStatus, key="nav/status"),
               "plan_request": Output(PlanRequest)}

    def on_start(self) -> None:
        p = self.params
        for frame in (p.map_frame, p.base_frame):
            if frame in FORBIDDEN_FRAMES:
                raise ValueError(f"frame {frame!r} is the simulator's ground truth: the navigator runs on its estimate")
        self.pose_of = EstimatedPose(self.tf, p.map_frame, p.base_frame)
        self.controller = PursuitController(p.controller)
        self.dt = 1.0 / p.rate_hz
        self.goals = self.jumps = 0
        self.status = NavStatus()
        self.goal_xy: tuple[float, float, float] | None = None
        self.scan_points: np.ndarray | None = None       # latest scan in base_link (N × 2)
        self.costmap: tuple[np.ndarray, GridGeometry] | None = None
        self.odom_stamp = -1
        self.velocity = (0.0, 0.0)
        self.due: int | None = None
        self.last_cmd: TwistStamped | None = None
        self.waypoints = list(p.waypoints)
        self.stops_after_end = 0
        self.exiting = False
        self._reset_goal_state()
        self._wait_for_nodes()
        self.schedule = SampleSchedule(self, self.dt, self.on_due, commands=True, resend=self.resend)
        self.every(1.0 / p.status_hz, self.publish_status)
        self.log.info("navigator: %.2f m/s, |ω| <= %.2f rad/s, goal tolerance %.2f m, %d waypoint(s)",
                      p.controller.speed, p.controller.max_turn_rate, p.controller.goal_tolerance_m, len(self.waypoints))

    def _wait_for_nodes(self) -> None:
        """Join the command schedule only once the nodes it relies on are up: a simulator in
        lockstep starts when the navigator announces, and its clock must not run while the planner
        is still compiling its search (the navigator would take it for dead)."""
        p = self.params
        for name in sorted(self.missing_nodes(p.wait_for_nodes, p.wait_for_nodes_s)):
            self.log.warning("%s is not up after %.0f s: going on without waiting for it", name, p.wait_for_nodes_s)

    def _reset_goal_state(self) -> None:
        self.plan_ok = False
        self.goal_offset = 0.0
        self.started_ns = self.last_plan_ns = self.progress_ns = self.blocked_since = 0
        self.best_distance = math.inf
        self.recovery: dict | None = None
        self.last_pose: tuple[float, float, float] | None = None
        self.recoveries_done = 0
        self.last_reason = ""
        self.speeds: list[float] = []

    # -- inputs -------------------------------------------------------------------------------------
    def on_odom(self, msg: Odometry) -> None:
        self.odom_stamp = max(self.odom_stamp, msg.header.stamp)
        self._tick_when_ready()

    def on_scan(self, msg: LaserScan) -> None:
        try:
            base = self.tf.lookup(self.params.base_frame, msg.header.frame_id, 0)
        except TransformError:
            return
        ok = msg.valid()
        b, r = msg.bearings()[ok], msg.ranges[ok].astype(np.float64)
        pts = base.apply(np.column_stack([r * np.cos(b), r * np.sin(b), np.zeros_like(r)]))
        self.scan_points = pts[:, :2]

    def on_costmap(self, msg: OccupancyGrid) -> None:
        try:
            self.costmap = from_occupancy(msg)
        except ValueError:
            pass   # the planner logs a bad map; here it only slows the rover

    def on_goal(self, msg: PoseStamped) -> None:
        self.goals += 1
        goal_id = f"goal-{self.goals}"
        refusal, goal = self._accept(msg)
        if refusal:
            self.log.warning("refused %s: %s", goal_id, refusal)
            self._publish(NavStatus(header=self._header(), state="failed", goal_id=goal_id, goal=msg,
                                    reason=f"refused: {refusal}"))
            return
        if self.status.state == "active":
            self._finish("cancelled", f"preempted by {goal_id}")
        self._reset_goal_state()
        self.goal_xy = goal
        self.started_ns = self.last_plan_ns = self.progress_ns = self.now()
        self.status = NavStatus(header=self._header(), state="active", goal_id=goal_id, goal=msg, phase="planning")
        self.controller.set_plan(np.empty((0, 2)))
        distance = self._distance_to_goal_or(float("nan"))
        self.timeout_ns = self._timeout_ns(distance)     # None until the distance is known
        self._request()
        self.log.info("%s accepted: (%.2f, %.2f, yaw %.2f) in %s, %.1f m away, timeout %s", goal_id, *goal,
                      self.params.map_frame, distance,
                      "when there is a pose" if self.timeout_ns is None else f"{self.timeout_ns / 1e9:.0f} s")
        self._publish(self.status)

    def _accept(self, msg: PoseStamped) -> tuple[str, tuple[float, float, float] | None]:
        """Why a goal is refused ("" if it is not) and the goal as (x, y, yaw) in map."""
        p = self.params
        pos, q = msg.pose.position, msg.pose.orientation
        values = (pos.x, pos.y, pos.z, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(v) for v in values):
            return "the goal has non-finite values", None
        norm = math.sqrt(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2)
        if norm < 1e-6:
            return "the goal's orientation is a zero quaternion", None
        frame = msg.header.frame_id or p.map_frame
        if frame in FORBIDDEN_FRAMES or frame == "world":
            return (f"frame {frame!r} is the simulator's ground truth; goals are given in {p.map_frame!r} "
                    "(the rover's own map) or a frame on its TF tree"), None
        yaw = q.yaw()
        x, y = pos.x, pos.y
        if frame != p.map_frame:
            try:
                tf = self.tf.lookup(p.map_frame, frame, 0)
            except TransformError as e:
                return f"cannot transform the goal from {frame!r} to {p.map_frame!r}: {e}", None
            x, y, _ = tf.apply(np.array([[x, y, pos.z]]))[0]
            yaw += tf.yaw
        if p.area is not None and not (p.area[0] <= x <= p.area[2] and p.area[1] <= y <= p.area[3]):
            return (f"the goal ({x:.2f}, {y:.2f}) is outside the operating area x ∈ [{p.area[0]}, {p.area[2]}], "
                    f"y ∈ [{p.area[1]}, {p.area[3]}]"), None
        try:
            here = self.pose_of.at(0, wait=False).translation
            d = math.hypot(x - here[0], y - here[1])
            if d > p.max_goal_distance_m:
                return f"the goal is {d:.1f} m away, beyond max_goal_distance_m = {p.max_goal_distance_m:.0f}", None
        except TransformError:
            pass   # no pose yet: the goal waits for one (and fails after wait_for_map_s)
        return "", (float(x), float(y), float(math.atan2(math.sin(yaw), math.cos(yaw))))

    def on_cancel(self, msg: NavCancel) -> None:
        if self.status.state == "active" and msg.goal_id in ("", self.status.goal_id):
            self._finish("cancelled", "cancelled on request")
        else:
            self.log.info("cancel for %r: no such active goal", msg.goal_id or "the active goal")

    def on_plan_result(self, msg: PlanResult) -> None:
        if self.status.state != "active" or msg.goal_id != self.status.goal_id:
            return
        self.last_plan_ns = self.now()
        if msg.ok:
            self.plan_ok = True
            self.goal_offset = msg.goal_offset_m
            plan = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in msg.path.poses])
            self.controller.set_plan(plan)
            if self.recovery is None or self.recovery["kind"] == "clear":
                self.recovery = None
                self._phase("driving")
            return
        self.plan_ok = False
        self.last_reason = msg.reason
        waiting = msg.reason.startswith(("no cost map", "no pose"))
        if waiting:
            self._phase("waiting", msg.reason)
        elif "in a hazard" in msg.reason or "too close to a hazard" in msg.reason:
            self._finish("failed", msg.reason)
        elif self.recovery is None:
            self._recover(msg.reason)

    # -- the command loop ---------------------------------------------------------------------------
    def on_due(self, stamp: int) -> None:
        self.due = stamp
        self._tick_when_ready()

    def _tick_when_ready(self) -> None:
        # The command for time t is computed from the state of t: wait for the odometry of t.
        if self.due is not None and self.odom_stamp >= self.due:
            stamp, self.due = self.due, None
            self.tick(stamp)

    def tick(self, stamp: int) -> None:
        v, w = 0.0, 0.0
        if self.status.state == "active":
            v, w = self._navigate(stamp)
        elif self.waypoints and self.status.state != "active":
            self._next_waypoint()
        elif self.params.exit_after_waypoints and self.params.waypoints and not self.exiting:
            self.exiting = True
            self.log.info("waypoints done: exiting")
            self._rt.request_stop()
        if (v, w) != (0.0, 0.0):
            # Every motion within the acceleration limits (recoveries, the final turn too); a stop
            # is a stop at once.
            c, (v0, w0) = self.params.controller, self.velocity
            v = float(np.clip(v, v0 - c.max_accel * self.dt, v0 + c.max_accel * self.dt))
            w = float(np.clip(w, w0 - c.max_angular_accel * self.dt, w0 + c.max_angular_accel * self.dt))
        self.send(v, w, stamp)

    def _navigate(self, stamp: int) -> tuple[float, float]:
        p = self.params
        now = stamp
        try:
            pose = self.pose_of.at(stamp)
        except TransformError as e:
            return self._wait_or_fail(now, f"no pose in {p.map_frame} yet: {e}")
        x, y, yaw = float(pose.translation[0]), float(pose.translation[1]), pose.yaw
        self._check_jump(x, y, yaw)
        self.status.pose = Pose2D(x=x, y=y, theta=yaw)
        if self.timeout_ns is None:
            self.timeout_ns = self._timeout_ns(math.hypot(self.goal_xy[0] - x, self.goal_xy[1] - y)) + now - self.started_ns
        if now - self.started_ns > self.timeout_ns:
            return self._finish("failed", f"timed out after {self.timeout_ns / 1e9:.0f} s, "
                                          f"{self._distance_to_goal_or(float('nan')):.1f} m from the goal")
        if now - self.last_plan_ns > p.planner_timeout_s * 1e9:
            return self._finish("failed", f"the planner is not responding (no plan result for "
                                          f"{(now - self.last_plan_ns) / 1e9:.1f} s): rover stopped")
        distance = math.hypot(self.goal_xy[0] - x, self.goal_xy[1] - y)
        if distance < self.best_distance - 0.2:
            self.best_distance, self.progress_ns = distance, now
        if self.recovery is not None:
            return self._run_recovery(now, x, y, yaw)
        if not self.plan_ok:
            if self.status.phase == "waiting":
                return self._wait_or_fail(now, self.status.reason)
            return 0.0, 0.0
        if now - self.progress_ns > p.stuck_s * 1e9:
            self.progress_ns = now
            self._recover(f"no progress towards the goal for {p.stuck_s:.0f} s")
            return 0.0, 0.0
        cmd = self.controller.compute_velocity_commands((x, y, yaw), self.velocity, self.dt,
                                                        self._cost_ahead(x, y, yaw))
        self.status.distance_remaining = cmd.remaining if not cmd.at_goal else distance
        # At the plan's end, which the planner may have moved off a goal too close to a hazard.
        if distance <= p.controller.goal_tolerance_m + (self.goal_offset if cmd.at_goal else 0.0):
            err = math.atan2(math.sin(self.goal_xy[2] - yaw), math.cos(self.goal_xy[2] - yaw))
            if abs(err) <= p.yaw_tolerance or p.yaw_tolerance > math.pi:
                return self._finish("succeeded", f"reached: {distance:.2f} m from the goal, heading off by "
                                                 f"{math.degrees(err):.0f}°")
            self._phase("turning to the goal's heading")
            w = math.copysign(min(p.controller.max_turn_rate, max(0.15, abs(err))), err)
            return self._blocked_check(now, 0.0, w)
        self._phase("turning on the spot" if cmd.turning_in_place else "driving")
        self.speeds.append(abs(cmd.v))
        return self._blocked_check(now, cmd.v, cmd.omega)

    def _check_jump(self, x: float, y: float, yaw: float) -> None:
        """The estimate moving further in one command period than the rover can (a loop closure
        corrected it): plan again from where it now is, and find it on the plan anew. The command's
        acceleration limits keep the rover from lurching meanwhile."""
        last, self.last_pose = self.last_pose, (x, y, yaw)
        if last is None:
            return
        reach = abs(self.velocity[0]) * self.dt + self.params.jump_m
        turned = abs(math.atan2(math.sin(yaw - last[2]), math.cos(yaw - last[2])))
        if math.hypot(x - last[0], y - last[1]) > reach or turned > abs(self.velocity[1]) * self.dt + 0.1:
            self.jumps += 1
            self.log.info("the estimate jumped %.2f m, %.1f° in one command period: replanning (%d so far)",
                          math.hypot(x - last[0], y - last[1]), math.degrees(turned), self.jumps)
            self.controller.relocate()
            self._request(replan=True)

    def _blocked_check(self, now: int, v: float, w: float) -> tuple[float, float]:
        """The safety stop: a return in the corridor ahead (or, turning on the spot, within the turn
        radius) stops the rover whatever the plan says."""
        obstacle = self._obstacle(v, w)
        if obstacle is None:
            self.blocked_since = 0
            return v, w
        if not self.blocked_since:
            self.blocked_since = now
            self.log.warning("safety stop: LiDAR return %.2f m ahead of the footprint; asking for a new plan", obstacle)
            self._request(replan=True)
        self._phase("safety stop", f"obstacle {obstacle:.2f} m ahead")
        if now - self.blocked_since > self.params.blocked_s * 1e9:
            self.blocked_since = 0
            self._recover(f"blocked by an obstacle {obstacle:.2f} m ahead for {self.params.blocked_s:.0f} s")
        return 0.0, 0.0

    def _obstacle(self, v: float, w: float) -> float | None:
        pts, s = self.scan_points, self.params.safety
        if pts is None or not len(pts):
            return None
        if abs(v) < 1e-3:
            near = np.hypot(pts[:, 0], pts[:, 1]) < s.turn_radius_m
            return float(np.hypot(*pts[near].T).min()) if near.any() and abs(w) > 1e-3 else None
        if v < 0:
            return None    # the scan looks ahead only; backing off retraces the way the rover came
        # The corridor's length is set by the cruise speed, not the speed of the moment: a rover
        # that has just stopped would otherwise see the corridor shrink, creep on and stop again.
        reach = s.front_m + s.stop_distance_m + self.params.controller.speed * 1.0
        if self.blocked_since:
            reach += 0.1   # hysteresis: clear by a margin before driving on
        ahead = (pts[:, 0] > 0) & (pts[:, 0] < reach) & (np.abs(pts[:, 1]) < s.half_width_m)
        if not ahead.any():
            return None
        return float(pts[ahead, 0].min() - s.front_m)

    def _cost_ahead(self, x: float, y: float, yaw: float) -> float:
        """The highest cost (0–1 of the traversable range) on the next half metre ahead of the rover."""
        if self.costmap is None:
            return 0.0
        costs, g = self.costmap
        d = np.linspace(0.0, 0.5, 6)
        row, col = g.to_cell(x + d * math.cos(yaw), y + d * math.sin(yaw))
        inside = g.contains(row, col)
        if not inside.any():
            return 0.0
        c = costs[row[inside], col[inside]].astype(int)
        return float(np.clip(c.max(), 0, 98)) / 98.0

    # -- recoveries -----------------------------------------------------------------------------------
    def _recover(self, reason: str) -> None:
        p = self.params
        self.last_reason = reason
        if self.recoveries_done >= p.max_recoveries or not p.recoveries:
            self._finish("failed", f"{reason}; gave up after {self.recoveries_done} recoveries")
            return
        kind = p.recoveries[self.recoveries_done % len(p.recoveries)]
        self.recoveries_done += 1
        self.status.recoveries = self.recoveries_done
        self.recovery = {"kind": kind, "started": self.now(), "start_pose": None}
        self.log.warning("%s: recovery %d/%d: %s (%s)", self.status.goal_id, self.recoveries_done,
                         p.max_recoveries, kind, reason)
        self._phase(f"recovery: {kind}", reason)
        if kind == "clear":
            self._request(replan=True, clear_radius=self.params.safety.turn_radius_m + 0.3)

    def _run_recovery(self, now: int, x: float, y: float, yaw: float) -> tuple[float, float]:
        r, p = self.recovery, self.params
        elapsed = (now - r["started"]) / 1e9
        if r["start_pose"] is None:
            r["start_pose"] = (x, y, yaw)
        x0, y0, yaw0 = r["start_pose"]
        done, v, w = False, 0.0, 0.0
        if r["kind"] == "clear":
            done = elapsed > 3.0            # the cleared plan's result ends it earlier (on_plan_result)
        elif r["kind"] == "back_off":
            done = math.hypot(x - x0, y - y0) >= p.back_off_m or elapsed > 10.0
            v = -0.5 * p.controller.speed
        elif r["kind"] == "turn":
            turned = abs(math.atan2(math.sin(yaw - yaw0), math.cos(yaw - yaw0)))
            done = turned >= math.pi / 2 or elapsed > 15.0
            w = self._free_side() * 0.6 * p.controller.max_turn_rate
            if w and self._obstacle(0.0, w) is not None:
                done = True
        elif r["kind"] == "wait":
            done = elapsed > 3.0
        if done:
            self.recovery = None
            self._phase("planning")
            self._request(replan=True)
            return 0.0, 0.0
        return v, w

    def _free_side(self) -> float:
        """+1 (left) or -1 (right): the side with the farther LiDAR returns."""
        pts = self.scan_points
        if pts is None or not len(pts):
            return 1.0
        left, right = pts[pts[:, 1] > 0], pts[pts[:, 1] <= 0]
        def mean_range(a):
            return float(np.hypot(*a.T).mean()) if len(a) else 100.0
        return 1.0 if mean_range(left) >= mean_range(right) else -1.0

    # -- helpers ------------------------------------------------------------------------------------
    def _wait_or_fail(self, now: int, reason: str) -> tuple[float, float]:
        if now - self.started_ns > self.params.wait_for_map_s * 1e9:
            return self._finish("failed", f"gave up waiting after {self.params.wait_for_map_s:.0f} s: {reason}")
        self._phase("waiting", reason)
        return 0.0, 0.0

    def _finish(self, state: str, reason: str) -> tuple[float, float]:
        st = self.status
        st.state, st.reason, st.phase = state, reason, ""
        st.elapsed_s = (self.now() - self.started_ns) / 1e9
        if state == "succeeded":
            st.distance_remaining = 0.0
        (self.log.info if state == "succeeded" else self.log.warning)(
            "%s %s after %.1f s: %s", st.goal_id, state, st.elapsed_s, reason)
        self.publish("plan_request", PlanRequest(header=self._header(), goal_id=st.goal_id, active=False))
        self.controller.set_plan(np.empty((0, 2)))
        self._publish(st)
        return 0.0, 0.0

    def _next_waypoint(self) -> None:
        wp = self.waypoints.pop(0)
        self.log.info("waypoint %d of %d", len(self.params.waypoints) - len(self.waypoints), len(self.params.waypoints))
        self.on_goal(PoseStamped(header=Header(stamp=self.now(), frame_id=self.params.map_frame),
                                 pose=Pose(position=Vector3(x=wp.x, y=wp.y), orientation=Quaternion.from_yaw(wp.yaw))))

    def _request(self, replan: bool = False, clear_radius: float = 0.0) -> None:
        gx, gy, gyaw = self.goal_xy
        goal = PoseStamped(header=Header(stamp=self.now(), frame_id=self.params.map_frame),
                           pose=Pose(position=Vector3(x=gx, y=gy), orientation=Quaternion.from_yaw(gyaw)))
        self.publish("plan_request", PlanRequest(header=self._header(), goal_id=self.status.goal_id, goal=goal,
                                                 replan=replan, clear_radius=clear_radius))

    def _timeout_ns(self, distance: float) -> int | None:
        p = self.params
        if p.timeout_s:
            return int(p.timeout_s * 1e9)
        return None if not math.isfinite(distance) else int(1e9 * (60.0 + 4.0 * distance / p.controller.speed))

    def _distance_to_goal_or(self, default: float) -> float:
        try:
            here = self.pose_of.at(0, wait=False).translation
        except TransformError:
            return default
        return math.hypot(self.goal_xy[0] - here[0], self.goal_xy[1] - here[1])

    def _phase(self, phase: str, reason: str = "") -> None:
        if (phase, reason) != (self.status.phase, self.status.reason):
            self.status.phase, self.status.reason = phase, reason
            self._publish(self.status)

    def _header(self) -> Header:
        return Header(stamp=self.now(), frame_id=self.params.map_frame)

    def publish_status(self) -> None:
        # Idle or done too: `sojourn nav status` (and a late viewer) hears it within a period.
        self._publish(self.status)
        # A request sent before the planner's subscription had matched is lost: ask again while
        # no result comes (a live planner answers every request at once).
        if self.status.state == "active" and self.now() - self.last_plan_ns > 1e9:
            self._request()

    def _publish(self, status: NavStatus) -> None:
        status.header = self._header()
        if status.state == "active" and status.goal_id == self.status.goal_id:
            status.elapsed_s = (self.now() - self.started_ns) / 1e9
            mean = float(np.mean(self.speeds[-100:])) if self.speeds else 0.0
            status.eta_s = status.distance_remaining / mean if mean > 1e-3 else float("nan")
        self.publish("status", status)

    def send(self, v: float, w: float, stamp: int) -> None:
        self.velocity = (v, w)
        self.last_cmd = TwistStamped(header=Header(stamp=stamp, frame_id=self.params.base_frame),
                                     twist=Twist(linear=Vector3(x=v), angular=Vector3(z=w)))
        self.publish("cmd_vel", self.last_cmd)

    def resend(self, stamp: int) -> None:
        if self.last_cmd is not None and self.last_cmd.header.stamp == stamp:
            self.publish("cmd_vel", self.last_cmd)

    def on_stop(self) -> None:
        if self.status.state == "active":
            self._finish("cancelled", "the navigator stopped")
        self.schedule.close()
