"""The planner's plan_path on cost maps the hazard map's own HazardGrid makes: a narrow gap, no path,
a start inside the inflation, a goal on a lethal cell, a goal too close to a rock for the footprint,
a goal beyond the map's window."""

from __future__ import annotations

import math

import numpy as np

from fixture_plugins import rock_field_grid

from sojourn.plugins.hazard_map.grid import CostConfig
from sojourn.plugins.navigation.costmap import INSCRIBED, GridGeometry
from sojourn.plugins.planner import Planner, plan_path


def costmap(rocks=(), walls=()) -> tuple[np.ndarray, GridGeometry]:
    g = GridGeometry.centred(0, 0, 20, 0.1)
    return rock_field_grid(g, rocks, walls).costs(), g


P = Planner.Params()


def length(path) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def clearance(path, rocks) -> float:
    dense = np.vstack([np.linspace(a, b, 20) for a, b in zip(path[:-1], path[1:])])
    return min(float(np.hypot(*(dense - (cx, cy)).T).min() - r) for cx, cy, r in rocks)


def test_round_a_rock_with_the_footprints_clearance():
    rocks = [(3.0, 0.0, 0.5)]
    path, reason, cost = plan_path(*costmap(rocks), (0.0, 0.0), (6.0, 0.0), P)
    assert reason == "" and tuple(path[0]) == (0.0, 0.0) and tuple(path[-1]) == (6.0, 0.0)
    assert clearance(path, rocks) > CostConfig().robot_radius_m
    assert 6.0 < length(path) < 7.5 and cost >= length(path) - 1e-6


def test_a_narrow_gap_is_taken_and_one_too_narrow_for_the_footprint_is_not():
    # A wall across x = 3 with a gap: 1.0 m wide (the rover needs 2 × 0.36 m plus the wall's cells).
    wide = [(3.0, -10.0, 3.0, -0.5), (3.0, 0.5, 3.0, 10.0)]
    path, reason, _ = plan_path(*costmap(walls=wide), (0.0, 0.0), (6.0, 0.0), P)
    assert reason == "" and abs(np.interp(3.0, path[:, 0], path[:, 1])) < 0.2     # through the gap
    narrow = [(3.0, -10.0, 3.0, -0.3), (3.0, 0.3, 3.0, 10.0)]
    path, reason, _ = plan_path(*costmap(walls=narrow), (0.0, 0.0), (6.0, 0.0), P)
    # The cost map is a 20 m window: beyond it the ground is unknown, and the way round is there.
    assert path is None or np.abs(path[:, 1]).max() > 9.0, "squeezed through a gap narrower than the rover"


def test_no_path_when_the_goal_is_walled_in():
    ring = [(5 + 1.5 * math.cos(a), 1.5 * math.sin(a), 0.35) for a in np.linspace(0, 2 * math.pi, 24, endpoint=False)]
    path, reason, _ = plan_path(*costmap(ring), (0.0, 0.0), (5.0, 0.0), P)
    assert path is None and "no path" in reason


def test_a_start_inside_the_inflation_still_plans_out():
    rocks = [(0.45, 0.0, 0.2)]                       # the rover's centre 0.25 m from its edge: inscribed
    costs, g = costmap(rocks)
    r, c = g.to_cell(0.0, 0.0)
    assert costs[int(r), int(c)] == INSCRIBED
    path, reason, _ = plan_path(costs, g, (0.0, 0.0), (-4.0, 2.0), P)
    assert reason == "" and length(path) < 6.0


def test_a_goal_on_a_lethal_cell_fails_with_the_reason_and_one_beside_a_rock_is_planned_near_it():
    rocks = [(4.0, 0.0, 0.5)]
    path, reason, _ = plan_path(*costmap(rocks), (0.0, 0.0), (4.0, 0.0), P)
    assert path is None and "in a hazard" in reason
    # 0.75 m from the rock's centre: 0.25 m from its edge, inside the inscribed zone; the nearest cell
    # the footprint can reach is within the planner's goal tolerance.
    path, reason, _ = plan_path(*costmap(rocks), (0.0, 0.0), (4.0, 0.75), P)
    assert reason == "" and 0.0 < math.dist(path[-1], (4.0, 0.75)) <= P.goal_tolerance_m
    # Deeper in (0.1 m from the edge): refused with the reason.
    path, reason, _ = plan_path(*costmap(rocks), (0.0, 0.0), (4.0, 0.6), P)
    assert path is None and "too close to a hazard" in reason


def test_a_goal_beyond_the_maps_window_is_planned_through_unknown_ground():
    path, reason, _ = plan_path(*costmap(), (0.0, 0.0), (25.0, 3.0), P)
    assert reason == "" and tuple(path[-1]) == (25.0, 3.0)
    assert abs(length(path) - math.hypot(25, 3)) < 0.5
