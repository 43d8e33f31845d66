"""The navigator's pure pursuit: where it drives at full speed and where it slows (no bus: a plain object)."""

import math

import numpy as np
import pytest

from sojourn.plugins.navigator.controller import PursuitConfig, PursuitController


def steady(controller: PursuitController, pose, cost_ahead=0.0, steps=40):
    """The command once the acceleration limits have let it settle (same pose every step)."""
    velocity = (0.0, 0.0)
    for _ in range(steps):
        cmd = controller.compute_velocity_commands(pose, velocity, 0.1, cost_ahead)
        velocity = (cmd.v, cmd.omega)
    return cmd


def arc(radius: float, length: float = 6.0) -> np.ndarray:
    """A left arc from the origin heading +x."""
    t = np.linspace(0.0, length / radius, 200)
    return np.column_stack([radius * np.sin(t), radius * (1.0 - np.cos(t))])


@pytest.fixture
def cfg():
    return PursuitConfig(speed=0.25)


def test_full_speed_on_straights_and_wide_arcs_slower_only_on_tight_ones(cfg):
    c = PursuitController(cfg)
    c.set_plan(np.column_stack([np.linspace(0, 10, 50), np.zeros(50)]))
    assert steady(c, (0.0, 0.0, 0.0)).v == pytest.approx(cfg.speed)
    c.set_plan(arc(2.0))                       # R = 2 m > min_radius: not slowed
    cmd = steady(c, (0.0, 0.0, 0.0))
    assert cmd.v == pytest.approx(cfg.speed, rel=1e-3) and cmd.omega > 0
    c.set_plan(arc(0.45, 2.0))                 # R = 0.45 m: about half speed, the arc kept
    cmd = steady(c, (0.0, 0.0, 0.0))
    assert 0.35 * cfg.speed < cmd.v < 0.65 * cfg.speed and not cmd.turning_in_place
    assert cmd.omega / cmd.v == pytest.approx(1 / 0.45, rel=0.25)


def test_slows_only_close_to_hazards_and_never_stops_for_them(cfg):
    c = PursuitController(cfg)
    c.set_plan(np.column_stack([np.linspace(0, 10, 50), np.zeros(50)]))
    far = steady(c, (0.0, 0.0, 0.0), cost_ahead=cfg.hazard_free_cost)
    half = steady(c, (0.0, 0.0, 0.0), cost_ahead=(1 + cfg.hazard_free_cost) / 2)
    near = steady(c, (0.0, 0.0, 0.0), cost_ahead=1.0)
    assert far.v == pytest.approx(cfg.speed)
    assert half.v == pytest.approx(cfg.speed * (1 - cfg.hazard_slowdown / 2))
    assert near.v == pytest.approx(cfg.speed * (1 - cfg.hazard_slowdown)) and near.v > 0


def test_turns_on_the_spot_when_the_plan_points_behind(cfg):
    c = PursuitController(cfg)
    c.set_plan(np.column_stack([np.linspace(0, -10, 50), np.zeros(50)]))
    cmd = steady(c, (0.0, 0.0, 0.0), steps=3)
    assert cmd.turning_in_place and cmd.v == 0.0 and abs(cmd.omega) > 0
    assert math.isclose(abs(steady(c, (0.0, 0.0, 0.0)).omega), cfg.max_turn_rate)
