"""Lockstep over real processes: the simulator, unpaced, waits for a deliberately slow sensor, so it
still gets every sample exactly on its schedule; two runs record the same lidar scans; a sensor
that dies is dropped and the run goes on."""

from __future__ import annotations

import time

import numpy as np

from conftest import Collector, Launched, launched, start, stop_launcher, wait_for
from test_mars_world import TINY
from sojourn.core import lockstep
from sojourn.schemas import LaserScan, Odometry, PoseStamped

LAUNCH = """
sigint_timeout_s: 3
clock: sim
plugins:
  - name: sim
    plugin: sim
    clock: wall
    params:
      real_time_factor: 0          # as fast as it can: only lockstep holds it back
      start_x: -2.0
      lockstep: {lockstep}
      lockstep_wait_for: [lidar, slow, dies, driver, probe]
      lockstep_timeout_s: 0.1      # the slow sampler is late at every sample: logged
  - name: lidar
    plugin: lidar
    params: {{world: {world}, rate_hz: 10, seed: 4}}
  - name: slow
    plugin: fixture_plugins:SlowSampler
    params: {{period_s: 0.25, delay_s: 0.2}}
  - name: dies
    plugin: fixture_plugins:SlowSampler
    params: {{period_s: 0.1, delay_s: 0.0, die_at_s: 1.0}}
    remap: {{sample: dies/sample}}
  - name: driver
    plugin: fixture_plugins:LockstepDriver
    params: {{wheel_velocity: 3.0}}
"""

END_S = 3.0


def join_lockstep(run: Launched):
    """This test as a lockstep member with no sample before the end: a simulator that waits for
    `probe` starts only now, once the test's collectors are listening."""
    return run.session.liveliness().declare_token(lockstep.schedule_key(run.namespace, "probe", 10**12, 0))


def run(tmp_path, namespace, port, lock: bool = True) -> tuple[dict[int, np.ndarray], list[int], str]:
    """One run until sim time END_S: the lidar's ranges by stamp, the slow sampler's stamps, the output."""
    world = tmp_path / "tiny.yaml"
    world.write_text(TINY)
    with launched(tmp_path, namespace, port, LAUNCH.format(world=world, lockstep=str(lock).lower()), "sim") as r:
        scans = Collector(r.session, f"{namespace}/scan", LaserScan)
        slow = Collector(r.session, f"{namespace}/sample", PoseStamped)
        token = join_lockstep(r)
        last = lambda c: c.items[-1].header.stamp if len(c) else 0  # noqa: E731
        wait_for(lambda: min(last(scans), last(slow)) >= END_S * 1e9, timeout=40, what=f"samples up to {END_S} s")
        token.undeclare()
    ranges = {s.header.stamp: np.asarray(s.ranges) for s in scans.items if s.header.stamp <= END_S * 1e9}
    return ranges, [s.header.stamp for s in slow.items if s.header.stamp <= END_S * 1e9], r.out


def test_lockstep_gives_a_slow_sensor_every_sample_and_two_runs_the_same_scans(tmp_path, namespace, port):
    scans, slow, out = run(tmp_path, namespace, port)
    # Every sample, exactly on the schedule: lidar at 10 Hz, the slow sampler (0.2 s of wall time
    # per 0.25 s of sim time, several times slower than the unpaced physics) at 4 Hz.
    assert sorted(scans) == [k * 100_000_000 for k in range(1, 31)], out
    assert slow == [k * 250_000_000 for k in range(1, 13)], out
    assert "LATE: slow" in out, out                          # the timeout names the late sensor
    assert "lockstep: dies has gone" in out, out             # a sensor that died was dropped ...
    # ... and the run went on past it (t = 1 s) to the end.
    ranges = np.stack([scans[t] for t in sorted(scans)])
    hits = np.isfinite(ranges)
    assert hits[0].sum() > 50                                # the rock ahead
    # The rover drove towards the rock: its nearest return comes closer.
    nearest = np.where(hits, ranges, np.inf).min(axis=1)
    assert nearest[-1] < nearest[0] - 0.3, nearest

    again, slow_again, out_again = run(tmp_path, namespace + "b", port)
    assert sorted(again) == sorted(scans), out_again
    assert slow_again == slow
    for t in scans:
        np.testing.assert_array_equal(again[t], scans[t], err_msg=f"scan at {t / 1e9:.1f} s")


CLOSED_LOOP = """
sigint_timeout_s: 3
clock: sim
plugins:
  - name: sim
    plugin: sim
    clock: wall
    params:
      real_time_factor: 0
      lockstep: true
      lockstep_wait_for: [follower, slow, probe]
      lockstep_timeout_s: 5
  - name: slow
    plugin: fixture_plugins:SlowSampler
    params: {{period_s: 0.05, delay_s: {delay}}}
  - name: follower
    plugin: path_follower
    params: {{track: "{track}", speed: 0.3, max_turn_rate: 0.6, lookahead: 0.4, rate_hz: 10}}
  - name: controller
    plugin: rover_controller
"""


def drive(tmp_path, namespace, port, delay_s: float) -> dict[int, tuple[float, ...]]:
    """The ground truth by stamp, up to sim time END_S, of a closed-loop drive along an arc."""
    track = tmp_path / "arc.yaml"
    track.write_text("frame: world\nwaypoints:\n" + "".join(
        f"  - [{2 * np.sin(a):.4f}, {2 - 2 * np.cos(a):.4f}]\n" for a in np.linspace(0, 1.5, 12)))
    with launched(tmp_path, namespace, port, CLOSED_LOOP.format(track=track, delay=delay_s), "sim") as r:
        truth = Collector(r.session, f"{namespace}/ground_truth", Odometry)
        token = join_lockstep(r)
        last = lambda: truth.items[-1].header.stamp if len(truth) else 0  # noqa: E731
        wait_for(lambda: last() >= END_S * 1e9, timeout=60, what=f"the ground truth up to {END_S} s")
        token.undeclare()
    assert "lockstep: follower commands every 0.100 s" in r.out, r.out
    poses = {}
    for m in truth.items:
        if m.header.stamp <= END_S * 1e9:
            p, q = m.pose.pose.position, m.pose.pose.orientation
            poses[m.header.stamp] = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    return poses


def test_a_closed_loop_drive_in_lockstep_is_the_same_however_slow_the_run(tmp_path, namespace, port):
    """Follower -> controller -> sim is in the handshake: each command, computed from the state of
    its time, acts from that time on. A run slowed down by a sampler taking 40 ms of wall time
    every 50 ms of sim time drives exactly the path of a run without the delay."""
    fast = drive(tmp_path, namespace, port, 0.0)
    slow = drive(tmp_path, namespace + "b", port, 0.04)
    common = sorted(set(fast) & set(slow))
    assert len(common) >= 0.9 * END_S * 50, (len(fast), len(slow))   # the 50 Hz ground truth, at least
    start_x, end_x = fast[common[0]][0], fast[common[-1]][0]
    assert end_x - start_x > 0.5 and fast[common[-1]][1] > 0.05, "the rover drove along the arc"
    differ = [t for t in common if fast[t] != slow[t]]
    assert not differ, f"{len(differ)} of {len(common)} poses differ, first at t={differ[0] / 1e9:.3f} s: " \
                       f"{fast[differ[0]]} vs {slow[differ[0]]}"


def test_a_command_sent_before_the_controller_was_up_is_asked_for_again(tmp_path, namespace, port):
    """The follower's first commands go nowhere (no controller yet): the simulator, still waiting
    for the drive command of that time after its timeout, repeats the clock of that time, the
    follower sends the command again, and the drive goes on once the controller is up."""
    track = tmp_path / "line.yaml"
    track.write_text("frame: world\nwaypoints:\n" + "".join(f"  - [{x}, 0.0]\n" for x in range(6)))
    body = CLOSED_LOOP.format(track=track, delay=0.0).replace("lockstep_timeout_s: 5", "lockstep_timeout_s: 1")
    body = body[:body.index("  - name: controller")]          # no controller in the launch file
    controller = None
    try:
        with launched(tmp_path, namespace, port, body, "sim", "follower") as r:
            truth = Collector(r.session, f"{namespace}/ground_truth", Odometry)
            token = join_lockstep(r)
            time.sleep(2.5)                                      # the sim is held at the first command time
            held = truth.items[-1].header.stamp
            assert held <= 200_000_000, held
            controller = start("run", "rover_controller", "--name", "controller", "--clock", "sim",
                               "--connect", f"tcp/127.0.0.1:{port}", "-n", namespace)
            wait_for(lambda: truth.items[-1].header.stamp >= 2e9, timeout=60, what="the drive to go on")
            assert truth.items[-1].pose.pose.position.x > 0.3   # it drove
            token.undeclare()
    finally:
        if controller is not None and controller.poll() is None:
            stop_launcher(controller)
    assert "the clock of that time repeated" in r.out, r.out
    assert "sent again (asked for by the simulator)" in r.out, r.out


def test_a_follower_that_ends_its_track_leaves_the_handshake_without_an_error(tmp_path, namespace, port):
    track = tmp_path / "short.yaml"
    track.write_text("frame: world\nwaypoints:\n  - [0.0, 0.0]\n  - [0.3, 0.0]\n  - [0.6, 0.0]\n")
    body = CLOSED_LOOP.format(track=track, delay=0.0).replace(
        "    plugin: path_follower\n", "    plugin: path_follower\n    required: true\n")
    with launched(tmp_path, namespace, port, body, "sim", "follower") as r:
        token = join_lockstep(r)
        out = r.finish(timeout=60)                   # the required follower ends the run at the track's end
        token.undeclare()
    assert "end of the track reached" in out and "lockstep: follower left" in out, out
    assert "follower has gone" not in out, out
