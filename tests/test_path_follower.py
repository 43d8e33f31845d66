"""The path follower: pure pursuit as pure functions, the packaged figure-eight track against the
world's clear corridor, and the plugin as a real process closing the loop with a unicycle."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from conftest import Collector, joined, run_file, start, wait_for
from sojourn.core import codec
from sojourn.plugins.mars_world.world import Figure8, WorldConfig, clear_distance
from sojourn.plugins.path_follower.pursuit import Track, pursue, pursuit_omega
from sojourn.plugins.path_follower.track import FIGURE8, figure8_points, load_track
from sojourn.schemas import Header, Odometry, Path, Pose, Quaternion, TwistStamped, Vector3
from sojourn.schemas.nav import PoseWithCovariance


def drive(track: Track, x=0.0, y=0.0, yaw=0.0, *, speed=0.05, max_turn_rate=0.05, lookahead=1.0, dt=0.2,
          max_time=None, goal_tolerance=0.2):
    """Integrate a unicycle under pursue(); returns the poses, commands and whether it finished."""
    progress, poses, cmds = 0.0, [], []
    max_time = max_time or 3 * track.length / speed
    for _ in range(int(max_time / dt)):
        c = pursue(track, x, y, yaw, progress, lookahead=lookahead, speed=speed, max_turn_rate=max_turn_rate,
                   goal_tolerance=goal_tolerance)
        assert c.progress >= progress - 1e-12
        progress = c.progress
        cmds.append(c)
        if c.done:
            return np.array(poses), cmds, True
        x += c.v * math.cos(yaw) * dt
        y += c.v * math.sin(yaw) * dt
        yaw += c.omega * dt
        poses.append((x, y, yaw))
    return np.array(poses), cmds, False


# -- pure pursuit ---------------------------------------------------------------------------------

def test_straight_line_from_an_offset_converges_and_stops_at_the_end():
    track = Track([(0, 0), (10, 0)])
    poses, cmds, done = drive(track, 0.0, 0.8, 0.0, speed=0.2, max_turn_rate=0.2)
    assert done
    assert abs(poses[-1][1]) < 0.05 and poses[-1][0] > 10 - 0.2 - 0.05
    half = poses[poses[:, 0] > 5]
    assert np.abs(half[:, 1]).max() < 0.1                       # converged by half way
    assert all(abs(c.omega) <= 0.2 + 1e-12 for c in cmds)
    assert cmds[-1].v == 0 and cmds[-1].omega == 0 and cmds[-1].progress == track.length


def test_an_arc_is_followed_within_tolerance_with_the_thesis_settings():
    a = np.linspace(0, math.pi, 80)
    track = Track(np.column_stack([4 * np.sin(a), 4 - 4 * np.cos(a)]))   # left half circle, r = 4 m
    poses, cmds, done = drive(track, speed=0.05, max_turn_rate=0.05, dt=0.5)
    assert done
    r = np.hypot(poses[:, 0], poses[:, 1] - 4)
    assert np.abs(r - 4).max() < 0.1
    # On the arc ω settles at v/r = 0.0125 rad/s, well inside the limit.
    mid = [c.omega for c in cmds[len(cmds) // 3: 2 * len(cmds) // 3]]
    assert np.mean(mid) == pytest.approx(0.05 / 4, rel=0.1)


def test_turn_rate_is_clamped_and_a_too_tight_curve_is_swung_wide():
    assert pursuit_omega(0, 0, 0, (1.0, 1.0), speed=1.0, max_turn_rate=0.05) == 0.05
    assert pursuit_omega(0, 0, 0, (1.0, -1.0), speed=1.0, max_turn_rate=0.05) == -0.05
    assert pursuit_omega(0, 0, 0, (-1.0, 0.1), speed=0.01, max_turn_rate=0.05) == 0.05   # behind: full turn
    assert pursuit_omega(0, 0, 0, (2.0, 0.0), speed=1.0, max_turn_rate=0.05) == 0.0
    # r = 0.5 m needs ω = 0.1 rad/s at 0.05 m/s: clipped to 0.05, the rover swings wide (r >= 1 m).
    a = np.linspace(0, math.pi, 60)
    track = Track(np.column_stack([0.5 * np.sin(a), 0.5 - 0.5 * np.cos(a)]))
    poses, cmds, _ = drive(track, speed=0.05, max_turn_rate=0.05, lookahead=0.3, dt=0.5, max_time=200)
    assert max(abs(c.omega) for c in cmds) == pytest.approx(0.05)
    assert np.hypot(poses[:, 0], poses[:, 1] - 0.5).max() > 0.6


def test_progress_never_goes_backwards_nor_takes_the_other_branch_at_a_crossing():
    track = Track(figure8_points(0.4))
    # At the crossing on the way back (second pass through the origin), the pose is at the origin
    # too: the window ahead keeps progress on the second pass, not the first.
    s_back = track.length / 2
    c = pursue(track, 0.0, 0.0, math.pi + 0.6, s_back - 0.3, lookahead=1.0, speed=0.05, max_turn_rate=0.05)
    assert c.progress == pytest.approx(s_back, abs=0.05)
    # A pose far behind (or anywhere off the track) does not move progress back.
    for xy in [(-20.0, 0.0), (7.0, 4.0), (0.0, 0.0)]:
        c = pursue(track, *xy, 0.0, 10.0, lookahead=1.0, speed=0.05, max_turn_rate=0.05)
        assert c.progress >= 10.0 and not c.done
        target_s = track.project(c.target, 10.0, 13.0)[0]
        assert target_s > 10.0                                   # the lookahead point is ahead
    # The track ends where it starts: being at the origin at the start is not the end.
    assert not pursue(track, 0.0, 0.0, 0.6, 0.0, lookahead=1.0, speed=0.05, max_turn_rate=0.05).done
    assert pursue(track, 0.05, 0.0, 0.6, track.length - 0.5, lookahead=1.0, speed=0.05, max_turn_rate=0.05).done


def test_laps_need_a_closed_track():
    closed = Track([(0, 0), (1, 0), (1, 1), (0, 0)])
    assert closed.repeated(3).length == pytest.approx(3 * closed.length)
    with pytest.raises(ValueError, match="closed"):
        Track([(0, 0), (1, 0)]).repeated(2)
    with pytest.raises(ValueError):
        Track([(0, 0)])


# -- the packaged track -----------------------------------------------------------------------------

def test_figure8_track_is_in_the_clear_corridor_and_starts_and_ends_at_the_origin():
    points, frame = load_track(FIGURE8)
    assert frame == "world"
    assert np.allclose(points[0], 0) and np.allclose(points[-1], 0)
    gaps = np.hypot(*np.diff(points, axis=0).T)
    assert gaps.min() >= 0.25 and gaps.max() <= 0.5
    assert np.array_equal(points, np.round(figure8_points(0.4), 4))  # the file is what the generator gives
    # Inside the default world's clear areas, well within the corridor, densely sampled.
    cfg = WorldConfig()
    dense = Track(points)
    samples = np.array([dense.point_at(s) for s in np.linspace(0, dense.length, 2000)])
    assert clear_distance(cfg, samples).max() == 0.0
    # On the corridor's centre line: within 2 cm of it (a 0.4 m chord on the 4 m loops sags 5 mm).
    f8 = next(a for a in cfg.clear if isinstance(a, Figure8))
    thin = WorldConfig(clear=[f8.model_copy(update={"width": 0.04})])
    assert clear_distance(thin, samples).max() == 0.0
    # Right turns (clockwise) and left turns both, and the crossing: the track passes the origin mid-way.
    d = np.diff(points, axis=0)
    turn = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    assert (turn < -1e-4).sum() > 20 and (turn > 1e-4).sum() > 20
    assert np.hypot(*points[len(points) // 2 - 2: len(points) // 2 + 3].T).min() < 0.3


def test_the_whole_figure8_with_the_thesis_settings_stays_in_the_corridor():
    track = Track(load_track(FIGURE8)[0])
    poses, cmds, done = drive(track, speed=0.05, max_turn_rate=0.05, dt=0.5)   # start heading +x
    assert done
    assert clear_distance(WorldConfig(), poses[:, :2]).max() == 0.0
    assert max(c.cross_track for c in cmds) < 0.5
    assert max(abs(c.omega) for c in cmds) <= 0.05


# -- the plugin, a real process ----------------------------------------------------------------

LAUNCH = """
sigint_timeout_s: 3
plugins:
  - name: follower
    plugin: sojourn.plugins.path_follower:PathFollower
    required: true
    params: {{track: "{track}", speed: 0.5, max_turn_rate: 1.0, lookahead: 0.4, rate_hz: 20,
              goal_tolerance: 0.15, path_period_s: 1.0}}
"""


class Unicycle:
    """Integrates cmd_vel and publishes the pose on ground_truth at 50 Hz, like a tiny simulator."""

    def __init__(self, session, ns: str, x=0.0, y=0.0, yaw=0.0):
        self.x, self.y, self.yaw, self.v, self.w = x, y, yaw, 0.0, 0.0
        self.lock = threading.Lock()
        self.cmds: list[tuple[float, float]] = []
        self.stamps: list[tuple[int, int, str]] = []   # (command's stamp, newest pose stamp then, frame)
        self.pose_stamp = 0
        self.trace: list[tuple[float, float]] = []
        self.pub = session.declare_publisher(f"{ns}/ground_truth")
        self.sub = session.declare_subscriber(f"{ns}/cmd_vel", self._on_cmd)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _on_cmd(self, sample) -> None:
        cmd = codec.decode(sample.payload.to_bytes(), TwistStamped)
        t = cmd.twist
        with self.lock:
            self.v, self.w = t.linear.x, t.angular.z
            self.stamps.append((cmd.header.stamp, self.pose_stamp, cmd.header.frame_id))
            self.cmds.append((self.v, self.w))

    def _run(self) -> None:
        dt, last = 0.02, time.monotonic()
        while not self.stop.wait(dt):
            now = time.monotonic()
            with self.lock:
                h = now - last
                self.x += self.v * math.cos(self.yaw) * h
                self.y += self.v * math.sin(self.yaw) * h
                self.yaw += self.w * h
                self.trace.append((self.x, self.y))
                pose = Pose(position=Vector3(x=self.x, y=self.y), orientation=Quaternion.from_yaw(self.yaw))
                stamp = self.pose_stamp = time.time_ns()
            last = now
            self.pub.put(codec.encode(Odometry(header=Header(stamp=stamp, frame_id="world"),
                                               child_frame_id="base_link", pose=PoseWithCovariance(pose=pose))))


def test_follower_process_drives_a_unicycle_along_a_short_track_and_stops(tmp_path, namespace, port):
    track = tmp_path / "l.yaml"
    track.write_text("frame: world\nwaypoints:\n" + "".join(
        f"  - [{x}, {y}]\n" for x, y in [(0, 0), (0.5, 0), (1, 0), (1.5, 0), (2, 0), (2, 0.5), (2, 1), (2, 1.5)]))
    f = run_file(tmp_path, namespace, port, LAUNCH.format(track=track))
    proc = start("launch", str(f))
    session = None
    try:
        session = joined(port, namespace, "follower")
        paths = Collector(session, f"{namespace}/path", Path)
        robot = Unicycle(session, namespace)
        time.sleep(0.5)
        assert not robot.cmds                                # no pose yet: no command
        robot.thread.start()
        wait_for(lambda: len(paths) >= 1, timeout=5, what="the path")
        assert len(paths.items[0].poses) == 8 and paths.items[0].header.frame_id == "world"
        out, _ = proc.communicate(timeout=30)                # required follower: the run ends with the track
        robot.stop.set()
        robot.thread.join()
        assert proc.returncode == 0, out
        assert "end of the track reached" in out, out
        with robot.lock:
            cmds, trace, end = list(robot.cmds), np.array(robot.trace), (robot.x, robot.y)
        assert math.hypot(end[0] - 2, end[1] - 1.5) < 0.3, (end, out)
        assert trace[:, 0].max() < 2.4 and trace[:, 1].min() > -0.3  # followed the L, not cut across
        assert max(abs(w) for _, w in cmds) <= 1.0
        assert any(v > 0 and w > 0.2 for v, w in cmds)       # the left turn
        assert cmds[-3:] == [(0.0, 0.0)] * 3                 # it stops, repeatedly
        # Each command is stamped with its command time, from a pose at least that recent.
        stamps = [s for s, _, _ in robot.stamps]
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
        moving = [(s, p, f) for (s, p, f), (v, _) in zip(robot.stamps, cmds) if v > 0]
        assert moving and all(p >= s and f == "base_link" for s, p, f in moving), moving[:3]
    finally:
        if session is not None:
            session.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
