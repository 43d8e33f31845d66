"""``sojourn nav``: send a goal to the navigator and follow it, cancel it, or read the status.

    sojourn nav goal 12 -3 --yaw 1.57 -n rover --wait     # prints progress; exit 0 reached, 1 not
    sojourn nav cancel -n rover
    sojourn nav status -n rover                           # the latest status (or --follow)
    sojourn nav report run.mcap -o out/ --world W.yaml    # a line per goal, scored on the ground truth
"""

from __future__ import annotations

import argparse
import math
import threading
import time

from sojourn.core import bus, codec
from sojourn.core.cli import _bus_args, _fail, _session
from sojourn.core.signals import Flag, stop_on_signals

GOAL_KEY, CANCEL_KEY, STATUS_KEY = "goal", "nav/cancel", "nav/status"
EXIT_REACHED, EXIT_NOT_REACHED, EXIT_NO_NAVIGATOR = 0, 1, 3


def register(sub) -> None:
    p = sub.add_parser("nav", help="navigation: send a goal, cancel it, read the navigator's status")
    actions = p.add_subparsers(dest="nav_action", required=True)
    g = actions.add_parser("goal", help="send a goal (PoseStamped) to the navigator")
    g.add_argument("x", type=float)
    g.add_argument("y", type=float)
    g.add_argument("--yaw", type=float, default=0.0, metavar="RAD", help="heading at the goal")
    g.add_argument("--frame", default="map", help="frame of the goal (default: map)")
    g.add_argument("--wait", action="store_true", help="print progress until the goal ends; exit status 0 "
                   "when it is reached, 1 when it fails or is cancelled")
    g.add_argument("--timeout", type=float, default=0.0, metavar="S", help="with --wait: give up after S wall "
                   "seconds (exit 1)")
    _bus_args(g)
    g.set_defaults(func=cmd_goal)
    c = actions.add_parser("cancel", help="cancel the active goal (or GOAL_ID)")
    c.add_argument("goal_id", nargs="?", default="")
    _bus_args(c)
    c.set_defaults(func=cmd_cancel)
    s = actions.add_parser("status", help="print the navigator's status")
    s.add_argument("--follow", "-f", action="store_true", help="keep printing changes")
    s.add_argument("--timeout", type=float, default=3.0, metavar="S", help="wait this long for a status")
    _bus_args(s)
    s.set_defaults(func=cmd_status)
    r = actions.add_parser("report", help="score a navigation recording on its ground truth: a line per goal "
                           "(outcome, time, path, arrival error, collisions) in report.md, and navigation.png")
    r.add_argument("recording")
    r.add_argument("-o", "--output", required=True, metavar="OUTDIR")
    r.add_argument("--world", help="the world YAML, to draw its rocks")
    r.add_argument("-n", "--namespace", default="rover", help="the run's namespace in the recording")
    r.set_defaults(func=cmd_report)


def cmd_report(a: argparse.Namespace) -> int:
    from pathlib import Path

    from sojourn.plugins.navigator.report import NavRun
    try:
        run = NavRun.read(a.recording, a.namespace)
    except (OSError, ValueError) as e:
        return _fail(str(e))
    results = run.goals()
    out = Path(a.output)
    out.mkdir(parents=True, exist_ok=True)
    text = f"# Navigation: {a.recording}\n\n{run.report(results)}"
    (out / "report.md").write_text(text)
    run.plot(out / "navigation.png", world=a.world, results=results)
    print(text, end="")
    print(f"wrote {out / 'report.md'} and {out / 'navigation.png'}")
    return 0 if results and all(g.state == "succeeded" for g in results) else 1


def describe(st) -> str:
    """One line for a NavStatus."""
    parts = [f"{st.goal_id or '-'} {st.state}"]
    if st.phase:
        parts.append(st.phase)
    if st.state == "active" or st.pose.x or st.pose.y:
        parts.append(f"at ({st.pose.x:.2f}, {st.pose.y:.2f})")
    if math.isfinite(st.distance_remaining):
        parts.append(f"{st.distance_remaining:.1f} m left")
    if math.isfinite(st.eta_s):
        parts.append(f"ETA {st.eta_s:.0f} s")
    parts.append(f"{st.elapsed_s:.0f} s")
    if st.recoveries:
        parts.append(f"{st.recoveries} recoveries")
    if st.reason:
        parts.append(f"— {st.reason}")
    return ", ".join(parts)


def _matches(st, x: float, y: float, yaw: float, frame: str) -> bool:
    g = st.goal
    return (g.header.frame_id == frame and abs(g.pose.position.x - x) < 1e-9 and abs(g.pose.position.y - y) < 1e-9
            and abs(math.atan2(math.sin(g.pose.orientation.yaw() - yaw), math.cos(g.pose.orientation.yaw() - yaw)))
            < 1e-6)


def cmd_goal(a: argparse.Namespace) -> int:
    from sojourn.plugins.navigation import FINAL_STATES, NavStatus
    from sojourn.schemas import Header, Pose, PoseStamped, Quaternion, Vector3

    if not all(math.isfinite(v) for v in (a.x, a.y, a.yaw)):
        return _fail("the goal must be finite numbers")
    msg = PoseStamped(header=Header(frame_id=a.frame), pose=Pose(position=Vector3(x=a.x, y=a.y),
                                                                  orientation=Quaternion.from_yaw(a.yaw)))
    done, result = Flag(), {"code": EXIT_NOT_REACHED, "id": None, "last": ""}
    lock = threading.Lock()

    def on_status(sample) -> None:
        try:
            st = codec.decode(sample.payload.to_bytes(), NavStatus)
        except codec.DecodeError:
            return
        with lock:
            if result["id"] is None:
                if not _matches(st, a.x, a.y, a.yaw, a.frame):
                    return
                result["id"] = st.goal_id
            if st.goal_id != result["id"] or done.is_set():
                return
            line = describe(st)
            key = (st.state, st.phase, st.reason)
            if key != result["last"] or time.monotonic() - result.get("printed", 0) > 5.0:
                print(line, flush=True)
                result["last"], result["printed"] = key, time.monotonic()
            if st.state in FINAL_STATES:
                result["code"] = EXIT_REACHED if st.state == "succeeded" else EXIT_NOT_REACHED
                done.set()

    stop_on_signals(done)
    with _session(a) as session:
        sub = session.declare_subscriber(bus.resolve_key(a.namespace, STATUS_KEY), on_status) if a.wait else None
        pub = session.declare_publisher(bus.resolve_key(a.namespace, GOAL_KEY))
        deadline = time.monotonic() + 3.0
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        if not pub.matching_status.matching:
            return _fail(f"no navigator subscribes to {bus.resolve_key(a.namespace, GOAL_KEY)} (is one running "
                         f"in namespace {a.namespace!r}?)", EXIT_NO_NAVIGATOR)
        pub.put(codec.encode(msg))
        print(f"goal ({a.x:.2f}, {a.y:.2f}, yaw {a.yaw:.2f}) in {a.frame} sent to {a.namespace}", flush=True)
        if not a.wait:
            time.sleep(0.1)
            return 0
        done.wait(a.timeout or None)
        sub.undeclare()
        if not done.is_set() or result["id"] is None:
            print("no status for this goal came back from the navigator" if result["id"] is None
                  else f"gave up waiting after {a.timeout:.0f} s", flush=True)
            return EXIT_NOT_REACHED
        return result["code"]


def cmd_cancel(a: argparse.Namespace) -> int:
    from sojourn.plugins.navigation import NavCancel
    with _session(a) as session:
        pub = session.declare_publisher(bus.resolve_key(a.namespace, CANCEL_KEY))
        deadline = time.monotonic() + 3.0
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        if not pub.matching_status.matching:
            return _fail(f"no navigator subscribes to {bus.resolve_key(a.namespace, CANCEL_KEY)}", EXIT_NO_NAVIGATOR)
        pub.put(codec.encode(NavCancel(goal_id=a.goal_id)))
        time.sleep(0.1)
    print(f"cancel sent ({a.goal_id or 'the active goal'})")
    return 0


def cmd_status(a: argparse.Namespace) -> int:
    from sojourn.plugins.navigation import NavStatus
    done, seen = Flag(), [None]

    def on_status(sample) -> None:
        try:
            st = codec.decode(sample.payload.to_bytes(), NavStatus)
        except codec.DecodeError:
            return
        line = describe(st)
        if line != seen[0]:
            print(line, flush=True)
        seen[0] = line
        if not a.follow:
            done.set()

    stop_on_signals(done)
    with _session(a) as session:
        sub = session.declare_subscriber(bus.resolve_key(a.namespace, STATUS_KEY), on_status)
        done.wait(None if a.follow else a.timeout)
        sub.undeclare()
    if seen[0] is None:
        return _fail(f"no status on {bus.resolve_key(a.namespace, STATUS_KEY)} within {a.timeout:.0f} s (the "
                     "navigator publishes it at every change and while a goal is active)", EXIT_NOT_REACHED)
    return 0
