"""The navigator with the real planner over real Zenoh, driving a planar rover (fixture_plugins.FlatRover:
cmd_vel integrated as a unicycle, a cost map made by the hazard map's own HazardGrid from round rocks,
and a LiDAR scan of them): goals reached round a rock, refused, failed, preempted, cancelled, timed
out; the safety stop and the recoveries; a dead planner; no map."""

from __future__ import annotations

import math
import os
import signal
import time

import numpy as np

from conftest import Collector, launched, sojourn, wait_for
from test_faults import node_pid

from sojourn.core import codec
from sojourn.plugins.navigation import NavStatus, PlanResult
from sojourn.schemas import Header, Odometry, Pose, PoseStamped, Quaternion, TwistStamped, Vector3

FAST = "{speed: 1.0, max_turn_rate: 1.5, max_accel: 2.0, max_angular_accel: 4.0, lookahead_m: 0.5}"


def body(rover: str, navigator: str = "") -> str:
    return f"""
        plugins:
          - name: rover
            plugin: fixture_plugins:FlatRover
            params: {rover}
          - name: planner
            plugin: planner
          - name: navigator
            plugin: navigator
            params: {{controller: {FAST}, {navigator}}}
    """


def goal_msg(x: float, y: float, yaw: float = 0.0, frame: str = "map") -> bytes:
    return codec.encode(PoseStamped(header=Header(frame_id=frame),
                                    pose=Pose(position=Vector3(x=x, y=y), orientation=Quaternion.from_yaw(yaw))))


def final(statuses: Collector, goal_id: str, timeout: float = 30.0) -> NavStatus:
    def done():
        with statuses.lock:
            return next((s for s in statuses.items if s.goal_id == goal_id and s.state in
                         ("succeeded", "failed", "cancelled")), None)
    return wait_for(done, timeout=timeout, what=f"{goal_id} to end")


def positions(odom: Collector) -> np.ndarray:
    with odom.lock:
        return np.array([(m.pose.pose.position.x, m.pose.pose.position.y) for m in odom.items])


def test_goals_reached_refused_failed_preempted_cancelled(tmp_path, namespace, port):
    rock = (3.0, 0.0, 0.6)
    with launched(tmp_path, namespace, port, body(f"{{rocks: [[{rock[0]}, {rock[1]}, {rock[2]}]]}}",
                                                  "area: [-20, -20, 20, 20]"),
                  "rover", "planner", "navigator") as run:
        s = run.session
        statuses = Collector(s, f"{namespace}/nav/status", NavStatus)
        odom = Collector(s, f"{namespace}/odom", Odometry)
        cmds = Collector(s, f"{namespace}/cmd_vel", TwistStamped)
        goals = s.declare_publisher(f"{namespace}/goal")
        wait_for(lambda: goals.matching_status.matching, what="the navigator's goal input")
        wait_for(lambda: len(odom) > 5, what="odometry")

        # A NaN goal is refused with the reason; a malformed payload is dropped; the navigator goes on.
        s.put(f"{namespace}/goal", b"not a message")
        goals.put(goal_msg(float("nan"), 1.0))
        refused = final(statuses, "goal-1")
        assert refused.state == "failed" and "non-finite" in refused.reason
        # A goal in the ground truth's frame is refused: the navigation runs on its own estimate.
        goals.put(goal_msg(1.0, 1.0, frame="world"))
        assert "ground truth" in final(statuses, "goal-2").reason

        # Off the operating area (the world's edge): refused.
        goals.put(goal_msg(50.0, 0.0))
        assert "outside the operating area" in final(statuses, "goal-3").reason

        # A goal inside the rock: failed at once with the reason, the rover not moved.
        goals.put(goal_msg(3.0, 0.0))
        in_rock = final(statuses, "goal-4")
        assert in_rock.state == "failed" and "in a hazard" in in_rock.reason, in_rock
        assert np.abs(positions(odom)).max() < 0.05

        # A goal behind the rock, through the CLI, waited for: reached round the rock.
        out = sojourn("nav", "goal", "6", "0", "--yaw", "0.5", "--wait", "--timeout", "60", "-n", namespace,
                      "--connect", f"tcp/127.0.0.1:{port}", timeout=90)
        assert out.returncode == 0, out.stdout
        assert "goal-5 succeeded" in out.stdout and "driving" in out.stdout, out.stdout
        track = positions(odom)
        assert math.hypot(*(track[-1] - (6.0, 0.0))) < 0.3
        clearance = np.hypot(track[:, 0] - rock[0], track[:, 1] - rock[1]).min() - rock[2]
        assert clearance > 0.36, f"came within {clearance:.2f} m of the rock's edge"
        assert abs(final(statuses, "goal-5").pose.theta - 0.5) < 0.3

        # Preempted by a new goal, which is then cancelled from the CLI: the rover stops.
        goals.put(goal_msg(6.0, 4.0))
        wait_for(lambda: any(st.goal_id == "goal-6" and st.phase == "driving" for st in list(statuses.items)),
                 what="goal-6 driving")
        goals.put(goal_msg(2.0, 4.0))
        preempted = final(statuses, "goal-6")
        assert preempted.state == "cancelled" and "preempted by goal-7" in preempted.reason
        wait_for(lambda: any(st.goal_id == "goal-7" and st.phase == "driving" for st in list(statuses.items)),
                 what="goal-7 driving")
        out = sojourn("nav", "cancel", "-n", namespace, "--connect", f"tcp/127.0.0.1:{port}")
        assert out.returncode == 0, out.stdout
        cancelled = final(statuses, "goal-7")
        assert cancelled.state == "cancelled" and "cancelled on request" in cancelled.reason
        time.sleep(0.5)
        with cmds.lock:
            assert all(c.twist.linear.x == 0 and c.twist.angular.z == 0 for c in cmds.items[-3:])
        out = sojourn("nav", "status", "-n", namespace, "--connect", f"tcp/127.0.0.1:{port}")
        assert out.returncode == 0 and "goal-7 cancelled" in out.stdout, out.stdout


def test_safety_stop_recoveries_and_a_timeout(tmp_path, namespace, port):
    # A rock that only the LiDAR sees (the map says free): the safety stop must hold the rover off
    # it, the recoveries run in turn, and the goal fails with the reason.
    ghost = (2.0, 0.0, 0.3)
    nav = "blocked_s: 0.8, max_recoveries: 3, stuck_s: 60"
    with launched(tmp_path, namespace, port, body(f"{{ghosts: [[{ghost[0]}, {ghost[1]}, {ghost[2]}]]}}", nav),
                  "rover", "planner", "navigator") as run:
        s = run.session
        statuses = Collector(s, f"{namespace}/nav/status", NavStatus)
        odom = Collector(s, f"{namespace}/odom", Odometry)
        goals = s.declare_publisher(f"{namespace}/goal")
        wait_for(lambda: goals.matching_status.matching and len(odom) > 5, what="the navigator and odometry")
        goals.put(goal_msg(4.0, 0.0))
        blocked = final(statuses, "goal-1", timeout=60)
        assert blocked.state == "failed" and "blocked by an obstacle" in blocked.reason, blocked
        assert "gave up after 3 recoveries" in blocked.reason and blocked.recoveries == 3
        phases = {st.phase for st in list(statuses.items)}
        assert {"safety stop", "recovery: clear", "recovery: back_off", "recovery: turn"} <= phases, phases
        track = positions(odom)
        gap = np.hypot(track[:, 0] - ghost[0], track[:, 1] - ghost[1]).min() - ghost[2]
        assert gap > 0.25, f"the safety stop let the rover within {gap:.2f} m of the obstacle"


def test_a_dead_planner_stops_the_rover_and_no_map_fails_after_waiting(tmp_path, namespace, port):
    with launched(tmp_path, namespace, port, body("{rocks: []}", "planner_timeout_s: 1.5"),
                  "rover", "planner", "navigator") as run:
        s = run.session
        statuses = Collector(s, f"{namespace}/nav/status", NavStatus)
        cmds = Collector(s, f"{namespace}/cmd_vel", TwistStamped)
        goals = s.declare_publisher(f"{namespace}/goal")
        wait_for(lambda: goals.matching_status.matching, what="the navigator's goal input")
        goals.put(goal_msg(20.0, 0.0))
        wait_for(lambda: any(st.phase == "driving" for st in list(statuses.items)), what="driving")
        os.kill(node_pid(s, namespace, "planner"), signal.SIGKILL)
        dead = final(statuses, "goal-1")
        assert dead.state == "failed" and "planner is not responding" in dead.reason, dead
        time.sleep(0.3)
        with cmds.lock:
            assert all(c.twist.linear.x == 0 for c in cmds.items[-3:])

    with launched(tmp_path, namespace, port, body("{publish_costmap: false}", "wait_for_map_s: 1.5"),
                  "rover", "planner", "navigator") as run:
        s = run.session
        statuses = Collector(s, f"{namespace}/nav/status", NavStatus)
        goals = s.declare_publisher(f"{namespace}/goal")
        wait_for(lambda: goals.matching_status.matching, what="the navigator's goal input")
        goals.put(goal_msg(2.0, 0.0))
        no_map = final(statuses, "goal-1")
        assert no_map.state == "failed" and "gave up waiting" in no_map.reason and "no cost map" in no_map.reason


def test_a_jump_of_the_estimate_replans_at_once_without_a_lurch(tmp_path, namespace, port):
    # 3 m into the drive the SLAM's correction jumps 0.4 m aside and 6° (a loop closure).
    rover = "{jump_after_m: 3.0, jump: [0.0, 0.4, 0.1]}"
    with launched(tmp_path, namespace, port, body(rover), "rover", "planner", "navigator") as run:
        s = run.session
        statuses = Collector(s, f"{namespace}/nav/status", NavStatus)
        results = Collector(s, f"{namespace}/plan_result", PlanResult)
        cmds = Collector(s, f"{namespace}/cmd_vel", TwistStamped)
        goals = s.declare_publisher(f"{namespace}/goal")
        wait_for(lambda: goals.matching_status.matching, what="the navigator's goal input")
        goals.put(goal_msg(8.0, 0.0))
        done = final(statuses, "goal-1", timeout=40)
        assert done.state == "succeeded", done
        phases = [st.phase for st in list(statuses.items)]
        assert not any(p.startswith("recovery") for p in phases), phases
        with results.lock:
            assert any(r.trigger == "replan" for r in results.items), [r.trigger for r in results.items]
        with cmds.lock:
            twist = np.array([(c.twist.linear.x, c.twist.angular.z) for c in cmds.items])
        moving = (np.abs(twist[1:]).sum(axis=1) > 0) & (np.abs(twist[:-1]).sum(axis=1) > 0)
        step = np.abs(np.diff(twist, axis=0))[moving]
        dt = 0.1
        assert step[:, 0].max() <= 2.0 * dt + 1e-6 and step[:, 1].max() <= 4.0 * dt + 1e-6, step.max(axis=0)
    assert "the estimate jumped" in run.out, run.out[-2000:]
