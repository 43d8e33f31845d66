"""Simulator benchmark: physics real-time factor at 1 ms steps (flat ground, the default rock field,
ODE and Bullet contacts), the wheel odometry's drift over a figure-eight drive, with exact
encoders (DART's contact alone) and with the Mars drift model, and the wall time to record the
whole figure-eight in lockstep with every sensor (launch/record_figure8.yaml, real processes),
with what that recording holds: samples per sensor against the schedule, and the drift of the
wheel odometry through the bus.

    .venv/bin/python bench/sim.py                 # about 10 min on an idle machine
    .venv/bin/python bench/sim.py --speed 0.05    # the thesis's speed: 4x the sim time
    .venv/bin/python bench/sim.py --quick         # smoke run
    .venv/bin/python bench/sim.py --only-recording RUN.mcap   # the recording's figures only

The drive is in process (RoverPhysics, no bus): the figure-eight of the default world (loops of
radius 4 m round (±7, 0), straights crossing at the origin, ~58 m), followed by pure pursuit on the
ground truth (0.6 m look-ahead), commanded through the rover controller's kinematics; the encoders (slip and
resolution, MARS_DRIFT below) feed wheel_odometry's DeadReckoning with MARS_RADIUS_SCALE. The
error is ‖ground truth − odometry‖ in the world frame, sampled every sim second.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sojourn.plugins.rover_controller.kinematics import wheel_commands  # noqa: E402
from sojourn.plugins.sim import Sim, make_physics  # noqa: E402
from sojourn.plugins.sojourner import RoverGeometry  # noqa: E402
from sojourn.plugins.wheel_odometry.odometry import DeadReckoning  # noqa: E402

G = RoverGeometry()
# The Mars-like drift settings documented in plugins/sim/__init__.py and docs/benchmarks.md.
MARS_DRIFT = dict(encoder_ticks=1024, slip=dict(mean=0.03, sigma=0.01, correlation_m=2.0, slope_gain=0.3,
                                                turn_gain=0.05, seed=1))
MARS_RADIUS_SCALE = 1.015


def real_time_factor(world: str, detector: str, seconds: float) -> float:
    physics = make_physics(Sim.Params(world=world, collision_detector=detector))
    physics.run(0.3)
    physics.command(np.full(6, 2.0), np.zeros(4))
    t = time.perf_counter()
    physics.run(seconds)
    return seconds / (time.perf_counter() - t)


def figure8_track() -> np.ndarray:
    """The default world's figure-eight centre line, (N, 2), from the origin heading up-right."""
    from sojourn.plugins.mars_world.world import Figure8
    return Figure8(shape="figure8").centerline(step_m=0.05)


def drift(world: str = "default", speed: float = 0.2, scale: float = 1.0, detector: str = "ode",
          drift_params: dict | None = None, radius_scale: float = MARS_RADIUS_SCALE,
          lookahead_m: float = 0.6) -> dict:
    """Drive the figure-eight (the first ``scale`` of it) steering by ground truth (pure pursuit)
    and compare the wheel odometry with the ground truth."""
    track = figure8_track()
    track = track[: max(2, int(len(track) * scale))]
    yaw0 = math.atan2(*(track[1] - track[0])[::-1])
    drift_params = MARS_DRIFT if drift_params is None else drift_params     # {}: exact encoders
    params = Sim.Params(world=world, collision_detector=detector, start_x=float(track[0, 0]),
                        start_y=float(track[0, 1]), start_yaw=yaw0, **drift_params)
    physics = make_physics(params)
    physics.run(0.5)
    odo = DeadReckoning(G, radius_scale)
    gt0 = physics.ground_truth()
    p0, c0, s0 = gt0.position[:2].copy(), math.cos(gt0.yaw), math.sin(gt0.yaw)

    def sample() -> float:
        _, pos, _ = physics.joint_states(measured=True)
        odo.update(pos[1], pos[4], round(physics.time_s * 1e9))
        est = p0 + np.array([c0 * odo.x - s0 * odo.y, s0 * odo.x + c0 * odo.y])
        return float(np.hypot(*(physics.ground_truth().position[:2] - est)))

    sample()
    errors, travelled, last = [], 0.0, physics.ground_truth().position.copy()
    i, n, steps = 0, len(track), 0
    limit = 3 * 0.05 * n / speed / 0.02            # steps: three times the track's time
    while steps < limit:
        gt = physics.ground_truth()
        xy = gt.position[:2]
        window = track[i:i + 40]
        i += int(np.argmin(np.hypot(*(window - xy).T)))
        if i >= n - 2 and np.hypot(*(track[-1] - xy)) < 0.1:
            break
        ahead = i + int(lookahead_m / 0.05)
        target = track[min(ahead, n - 1)]
        if ahead >= n:   # past the end: aim beyond it along the last direction, to reach it
            target = track[-1] + (track[-1] - track[-2]) / 0.05 * (ahead - n + 1) * 0.05
        alpha = math.remainder(math.atan2(target[1] - xy[1], target[0] - xy[0]) - gt.yaw, math.tau)
        wheels, steering, _ = wheel_commands(speed, 2 * speed * math.sin(alpha) / lookahead_m, G)
        physics.command(wheels, steering)
        physics.run(0.02)                          # control and odometry at 50 Hz
        steps += 1
        e = sample()
        pos = physics.ground_truth().position
        travelled += float(np.linalg.norm(pos[:2] - last[:2]))
        last = pos.copy()
        if steps % 50 == 0:
            errors.append(e)
    physics.command(np.zeros(6), np.zeros(4))
    physics.run(0.5)
    final = sample()
    return dict(mean=float(np.mean(errors)), final=final, distance=travelled, odometer=odo.distance,
                sim_s=physics.time_s, completed=bool(steps < limit))


def sensor_costs(repeat: int) -> dict[str, float]:
    """ms per lidar scan (1000 beams) and per camera frame, rendered as the plugins render them."""
    from sojourn.core.transforms import RigidTransform, quat_from_rpy
    from sojourn.plugins.lidar import Lidar, cast_scan
    from sojourn.plugins.mars_world import DEFAULT_WORLD, build_meshes, load_world, raycasting_scene
    from sojourn.plugins.stereo_camera.sample import bench as camera_bench, start_pose

    cfg = load_world(DEFAULT_WORLD)
    scene, p = raycasting_scene(build_meshes(cfg)), Lidar.Params()
    sensor = start_pose(cfg) @ RigidTransform(np.array(p.mount_xyz), quat_from_rpy(*p.mount_rpy))
    bearings = np.linspace(-np.pi / 2, np.pi / 2, p.samples)
    cast_scan(scene, sensor, bearings)
    times = []
    for _ in range(repeat * 10):
        t = time.perf_counter()
        cast_scan(scene, sensor, bearings)
        times.append(time.perf_counter() - t)
    return {"lidar 1000 beams ms/scan": 1000 * float(np.median(times)), **camera_bench(repeat)}


SENSOR_KEYS = {"lidar (scan)": ("scan", 10.0), "depth camera (camera_info)": ("camera_info", None),
               "stereo left (camera_info)": ("left/camera_info", None)}


def record_lockstep(out: str, speed: float, camera_hz: float, wall_limit_s: float | None = None) -> float:
    """Record the figure-eight in lockstep with every sensor, as fast as it goes; wall seconds."""
    import subprocess
    cmd = [sys.executable, "-m", "sojourn.core.cli", "launch", str(Path(__file__).resolve().parents[1] /
                                                                 "launch/record_figure8.yaml"),
           "--arg", "rtf=0", "--arg", "lockstep=true", "--arg", f"speed={speed}",
           "--arg", f"max_turn={speed}", "--arg", f"camera_hz={camera_hz:g}", "--arg", f"out={out}"]
    if wall_limit_s:
        cmd += ["--for", str(wall_limit_s)]
    t = time.perf_counter()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def recording_figures(path: str, camera_hz: float) -> dict:
    """Sim duration, per-sensor samples (count, expected from the schedule, how many off it) and the
    wheel odometry's error against the ground truth (mean over its samples and final), from a recording."""
    from sojourn.core.recording import read_messages
    from sojourn.core.transforms import RigidTransform

    stamps: dict[str, list[int]] = {k: [] for k in SENSOR_KEYS}
    tracks: dict[str, tuple[list[int], list[tuple[float, float, float]]]] = {"ground_truth": ([], []), "odom": ([], [])}
    end = 0
    by_key = {f"rover/{key}": name for name, (key, _) in SENSOR_KEYS.items()}
    topics = [*by_key, "rover/clock", "rover/ground_truth", "rover/odom"]
    for key, _type, _t, msg in read_messages(path, topics):
        if key == "rover/clock":
            end = max(end, msg.clock)
        elif key in by_key:
            stamps[by_key[key]].append(msg.header.stamp)
        else:
            p = msg.pose.pose
            track = tracks[key.rsplit("/", 1)[1]]
            track[0].append(msg.header.stamp)
            track[1].append((p.position.x, p.position.y, p.orientation.yaw()))
    sensors = {}
    for name, (_, hz) in SENSOR_KEYS.items():
        period = round(1e9 / (hz or camera_hz))
        got = np.array(sorted(stamps[name]), dtype=np.int64)
        sensors[name] = dict(count=len(got), expected=end // period, off_schedule=int(np.sum(got % period != 0)),
                             duplicates=int(len(got) - len(np.unique(got))))
    (t_gt, gt), (t_od, od) = ((np.array(t), np.array(p).reshape(-1, 3)) for t, p in tracks.values())
    # The odom frame starts where the rover does: put the odometry in the world through the
    # ground truth at its first sample, as plugins/mars_world/plot.py draws it.
    start = RigidTransform.from_pose2d(*gt[min(np.searchsorted(t_gt, t_od[0]), len(gt) - 1)])
    od_xy = start.apply(np.column_stack([od[:, :2], np.zeros(len(od))]))[:, :2]
    err = np.hypot(*(np.column_stack([np.interp(t_od, t_gt, gt[:, k]) for k in (0, 1)]) - od_xy).T)
    return dict(sim_s=end / 1e9, sensors=sensors, distance=float(np.sum(np.hypot(*np.diff(gt[:, :2], axis=0).T))),
                mean=float(err.mean()), final=float(err[-1]))


def print_recording(path: str, camera_hz: float, wall_s: float | None) -> None:
    r = recording_figures(path, camera_hz)
    wall = f"{wall_s:.0f} s wall" if wall_s else "wall time not measured here"
    print(f"  {path}: {r['sim_s']:.1f} s of sim time, {wall}"
          + (f" (real-time factor {r['sim_s'] / wall_s:.2f})" if wall_s else ""))
    print(f"{'sensor':<30}{'samples':>9}{'expected':>10}{'off schedule':>14}{'duplicates':>12}")
    for name, c in r["sensors"].items():
        print(f"{name:<30}{c['count']:>9}{c['expected']:>10}{c['off_schedule']:>14}{c['duplicates']:>12}")
    print(f"wheel odometry through the bus: {r['distance']:.2f} m driven, error mean {r['mean']:.2f} m, "
          f"final {r['final']:.2f} m ({100 * r['final'] / r['distance']:.1f} % of the distance); thesis: 4.04 m mean",
          flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=0.2, help="drive speed, m/s (thesis: 0.05)")
    ap.add_argument("--quick", action="store_true", help="short runs: a smoke test, not a measurement")
    ap.add_argument("--seconds", type=float, default=5.0, help="sim seconds per real-time-factor run")
    ap.add_argument("--camera-hz", type=float, default=2.0, help="depth and stereo rate of the lockstep recording")
    ap.add_argument("--out", default="runs/bench/figure8_lockstep.mcap", help="where the lockstep recording goes")
    ap.add_argument("--only-recording", metavar="MCAP", help="print only the figures of this recording (made "
                    "with --camera-hz); records nothing")
    a = ap.parse_args()
    if a.only_recording:
        print_recording(a.only_recording, a.camera_hz, None)
        return
    seconds = 1.0 if a.quick else a.seconds
    print(f"physics real-time factor, 1 ms steps, driving at 0.13 m/s ({seconds:g} sim s each)")
    print(f"{'ground':<22}{'detector':<10}{'real-time factor':>18}")
    for world, label in (("", "flat"), ("default", "rock field (default)")):
        for det in ("ode", "bullet"):
            print(f"{label:<22}{det:<10}{real_time_factor(world, det, seconds):>17.1f}x", flush=True)
    print("\nsensor cost per sample at the default world's start pose (median wall ms, this machine)")
    for name, ms in sensor_costs(3 if a.quick else 10).items():
        print(f"{name:<36}{ms:>9.2f}", flush=True)
    scale = 0.1 if a.quick else 1.0
    print(f"\nwheel odometry drift over the figure-eight{' (first 10 %, --quick)' if a.quick else ''}, "
          f"default world, ODE, {a.speed:g} m/s, pure pursuit on ground truth")
    print(f"  Mars model: encoder_ticks {MARS_DRIFT['encoder_ticks']}, slip {MARS_DRIFT['slip']}, "
          f"radius_scale {MARS_RADIUS_SCALE}")
    print(f"{'odometry':<34}{'driven m':>9}{'odometer m':>11}{'mean err m':>11}{'final err m':>12}"
          f"{'final/dist':>11}{'wall s':>8}")
    for label, kw in (("DART contact only (exact encoders)", dict(drift_params={}, radius_scale=1.0)),
                      ("Mars model (slip, ticks, radius)", {})):
        t = time.perf_counter()
        r = drift(speed=a.speed, scale=scale, **kw)
        print(f"{label:<34}{r['distance']:>9.2f}{r['odometer']:>11.2f}{r['mean']:>11.2f}{r['final']:>12.2f}"
              f"{100 * r['final'] / r['distance']:>10.1f}%{time.perf_counter() - t:>8.0f}"
              f"{'' if r['completed'] else '  NOT COMPLETED'}", flush=True)
    print(f"\nrecording the figure-eight in lockstep with every sensor (launch/record_figure8.yaml, rtf 0, "
          f"{a.speed:g} m/s, cameras at {a.camera_hz:g} Hz{', 30 s of wall time only (--quick)' if a.quick else ''})")
    wall = record_lockstep(a.out, a.speed, a.camera_hz, 30 if a.quick else None)
    print_recording(a.out, a.camera_hz, wall)


if __name__ == "__main__":
    main()
