"""The simulator on a mars_world terrain (cached OBJ + URDF, the rover dropped onto the relief) and
its wheel encoders (slip on soil, resolution), in process."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sojourn.plugins.mars_world import height_at, load_world
from sojourn.plugins.mars_world.world import DEFAULT_WORLD
from sojourn.plugins.sim import Encoders, Sim, SlipModel, make_physics, terrain
from sojourn.plugins.sojourner import RoverGeometry
from sojourn.plugins.wheel_odometry.odometry import DeadReckoning

G = RoverGeometry()
TICK = 2 * math.pi / 1024

SMALL_WORLD = """
seed: 3
gravity: [0, 0, -9.81]
friction: 0.6
ground: {size: [40, 40], relief_m: 0.1, coarse_cell_m: 5}
rock_field:
  size: [8, 8]
  rocks: []
  ring: {count: 0}
  overhangs: {count: 0}
clear: []
"""


@pytest.fixture(autouse=True)
def cache(tmp_path_factory, monkeypatch):
    # One cache for the module's tests: the default world is built once.
    monkeypatch.setenv("SOJOURN_CACHE", str(tmp_path_factory.getbasetemp() / "sojourn-cache"))


@pytest.fixture(scope="module")
def rock_field():
    return load_world(DEFAULT_WORLD)


def above_ground(physics, cfg) -> float:
    p = physics.ground_truth().position
    return float(p[2] - height_at(cfg, p[0], p[1]))


@pytest.mark.parametrize("x,y,yaw", [(0.0, 0.0, 0.6), (7.0, 4.0, 0.0)])
def test_the_rover_rests_on_the_relief_and_drives_on_it(rock_field, x, y, yaw):
    physics = make_physics(Sim.Params(world="default", start_x=x, start_y=y, start_yaw=yaw))
    assert physics.world.getSkeleton("world") is not None and physics.world.getSkeleton("ground") is None
    physics.run(1.0)
    gt = physics.ground_truth()
    assert np.hypot(*(gt.position[:2] - (x, y))) < 0.01 and np.linalg.norm(gt.linear) < 0.01
    assert above_ground(physics, rock_field) == pytest.approx(G.wheel_radius, abs=0.01)
    physics.command(np.full(6, 2.0), np.zeros(4))
    physics.run(3.0)
    gt = physics.ground_truth()
    assert np.hypot(*(gt.position[:2] - (x, y))) == pytest.approx(3.0 * 2.0 * G.wheel_radius, rel=0.15)
    assert above_ground(physics, rock_field) == pytest.approx(G.wheel_radius, abs=0.015)


def test_the_world_s_gravity_and_friction_apply_unless_the_params_set_them(tmp_path):
    path = tmp_path / "small.yaml"
    path.write_text(SMALL_WORLD)
    physics = make_physics(Sim.Params(world=str(path)))
    assert np.allclose(physics.world.getGravity(), (0, 0, -9.81)) and physics.friction == pytest.approx(0.6)
    physics = make_physics(Sim.Params(world=str(path), gravity=(0, 0, -3.71), friction=1.0))
    assert np.allclose(physics.world.getGravity(), (0, 0, -3.71)) and physics.friction == 1.0
    physics = make_physics(Sim.Params())                 # no world: flat ground, Mars, μ = 1
    assert physics.world.getSkeleton("ground") is not None
    assert np.allclose(physics.world.getGravity(), (0, 0, -3.71)) and physics.friction == 1.0


def test_the_terrain_is_cached_by_its_configuration(tmp_path):
    path = tmp_path / "small.yaml"
    path.write_text(SMALL_WORLD)
    cfg = load_world(path)
    urdf = terrain.terrain_urdf(cfg, root=tmp_path / "cache")
    assert urdf.is_file() and (urdf.parent / "ground.obj").is_file()
    mtime = urdf.stat().st_mtime_ns
    assert terrain.terrain_urdf(cfg, root=tmp_path / "cache") == urdf and urdf.stat().st_mtime_ns == mtime
    other = terrain.terrain_urdf(cfg.model_copy(update={"seed": 4}), root=tmp_path / "cache")
    assert other != urdf and other.parent.parent == urdf.parent.parent
    assert terrain.resolve_world("default") == DEFAULT_WORLD


def test_encoder_angles_are_whole_ticks():
    enc = Encoders(2, G.wheel_radius, ticks_per_rev=1024)
    enc.update(np.zeros(2))
    for a in np.linspace(0, 3, 50):
        enc.update(np.array([a, -a]))
        ticks = enc.angles() / TICK
        assert np.allclose(ticks, np.round(ticks), atol=1e-6)
        assert np.all(enc.angles() <= [a, -a]) and np.all(enc.angles() > np.array([a, -a]) - TICK)
    physics = make_physics(Sim.Params(encoder_ticks=1024))
    physics.command(np.full(6, 1.0), np.zeros(4))
    physics.run(1.0)
    _, measured, _ = physics.joint_states(measured=True)
    _, true, _ = physics.joint_states()
    assert np.allclose(measured[:6] / TICK, np.round(measured[:6] / TICK), atol=1e-6)
    assert np.all(np.abs(measured[:6] - true[:6]) < TICK + 0.01)   # one tick, and ≤ 10 ms of motion
    assert np.array_equal(measured[6:], true[6:])                   # steering is exact


def test_a_constant_slip_makes_the_wheels_turn_1_over_1_minus_s_more():
    enc = Encoders(6, G.wheel_radius, SlipModel(mean=0.05))
    for a in np.linspace(0, 10, 101):
        enc.update(np.full(6, a))
    assert np.allclose(enc.angles(), 10 / 0.95)


@pytest.mark.parametrize("mean", [0.03, 0.08])
def test_with_slip_the_odometry_overestimates_the_distance_by_the_mean_slip(mean):
    physics = make_physics(Sim.Params(encoder_ticks=1024, slip=SlipModel(mean=mean, sigma=0.01, seed=5)))
    physics.run(0.3)
    odo = DeadReckoning(G)
    start = physics.ground_truth().position.copy()
    physics.command(np.full(6, 3.0), np.zeros(4))
    for _ in range(300):     # 6 s at 50 Hz, ≈ 1.2 m
        physics.run(0.02)
        _, pos, _ = physics.joint_states(measured=True)
        odo.update(pos[1], pos[4], round(physics.time_s * 1e9))
    true = float(np.linalg.norm(physics.ground_truth().position - start))
    assert odo.distance / true == pytest.approx(1 / (1 - mean), abs=0.015)


def test_the_same_seed_gives_the_same_encoder_sequence():
    def run(seed: int) -> np.ndarray:
        physics = make_physics(Sim.Params(encoder_ticks=4096, slip=SlipModel(mean=0.03, sigma=0.02, seed=seed,
                                                                             correlation_m=0.2)))
        physics.command(np.full(6, 3.0), np.zeros(4))
        out = []
        for _ in range(20):
            physics.run(0.05)
            out.append(physics.joint_states(measured=True)[1][:6])
        return np.array(out)

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_the_slip_varies_along_the_drive_and_grows_uphill_and_in_turns():
    m = SlipModel(mean=0.03, sigma=0.01, correlation_m=1.0, slope_gain=0.5, turn_gain=0.1, seed=2)
    flat, hill, turn = (Encoders(6, G.wheel_radius, m) for _ in range(3))
    seen = []
    for a in np.linspace(0, 300, 3001):          # ≈ 20 m of wheel travel
        flat.update(np.full(6, a))
        hill.update(np.full(6, a), pitch=0.1)
        turn.update(np.full(6, a), curvature=0.25)
        seen.append(flat.slip.copy())
    seen = np.array(seen[1000:])
    assert seen.mean() == pytest.approx(0.03, abs=0.005) and 0.005 < seen.std() < 0.02
    assert np.ptp(seen[:, 0]) > 0.02                     # not constant along the drive
    assert hill.slip.mean() == pytest.approx(0.03 + 0.05, abs=0.01)
    assert turn.slip.mean() == pytest.approx(0.03 + 0.025, abs=0.01)


SIM_WORLD_LAUNCH = """
sigint_timeout_s: 5
plugins:
  - name: sim
    plugin: sojourn.plugins.sim:Sim
    params: {{real_time_factor: 2.0, world: default, start_x: 7.0, start_y: 4.0, encoder_ticks: 1024,
              slip: {{mean: 0.03, sigma: 0.01, seed: 1}}}}
"""


def test_the_sim_plugin_loads_the_world_and_publishes_encoder_angles(tmp_path, namespace, port, rock_field):
    import subprocess

    from conftest import Collector, ENV, SOJOURN, joined, run_file, stop_launcher, wait_for

    from sojourn.schemas import JointState, Odometry

    launch = run_file(tmp_path, namespace, port, SIM_WORLD_LAUNCH.format())
    proc = subprocess.Popen([*SOJOURN, "launch", str(launch)], env={**ENV, "SOJOURN_CACHE": str(tmp_path / "c")},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    session = None
    try:
        session = joined(port, namespace, "sim")
        truth = Collector(session, f"{namespace}/ground_truth", Odometry)
        joints = Collector(session, f"{namespace}/joint_states", JointState)
        wait_for(lambda: len(truth) >= 5 and truth.items[-1].header.stamp > 1_000_000_000, timeout=20,
                 what="a second of ground truth")
        p = truth.items[-1].pose.pose.position
        assert (p.x, p.y) == pytest.approx((7.0, 4.0), abs=0.01)
        assert p.z - height_at(rock_field, p.x, p.y) == pytest.approx(G.wheel_radius, abs=0.01)
        ticks = np.asarray(joints.items[-1].position[:6]) / TICK
        assert np.allclose(ticks, np.round(ticks), atol=1e-6)
        assert (tmp_path / "c" / "worlds").is_dir()
    finally:
        if session is not None:
            session.close()
        if proc.poll() is None:
            out = stop_launcher(proc)
            assert "Traceback" not in out, out
