"""End to end over real processes: the rover in DART drives itself round a rock to a goal behind it on
the SLAM's pose (navigate_lidar.yaml: LiDAR, depth camera, wheel odometry, SLAM, hazard map, planner,
navigator, in lockstep), without a collision; and nothing of the navigation reads the ground truth."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

from conftest import ROOT, sojourn

from sojourn.plugins.navigator.report import NavRun

ROCK = (3.0, 0.0, 1.0)       # x, y, width: 0.6 m tall, 0.48 m above the ground once buried


def _world(tmp_path: Path) -> Path:
    world = tmp_path / "rock_ahead.yaml"
    world.write_text(f"""
seed: 5
ground: {{size: [40, 40], relief_m: 0.03, fine_margin_m: 3}}
rock_field:                 # the boulder in the way, and a ring of rocks round the field for the SLAM
  center: [3, 0]              # to match on (a LiDAR seeing one rock alone cannot hold its heading)
  size: [16, 12]
  rocks: []
  ring: {{count: 14, size_m: 1.5}}
  overhangs: {{count: 0}}
  placed: [{{name: boulder, center: [{ROCK[0]}, {ROCK[1]}], width_m: {ROCK[2]}, height_m: 0.6}}]
clear: []
""")
    return world


def test_a_goal_behind_a_rock_is_reached_without_a_collision_on_the_slams_pose(tmp_path, port):
    world = _world(tmp_path)
    launch = (ROOT / "launch" / "navigate_lidar.yaml").read_text()
    launch = launch.replace("file: nav_sim.yaml", f"file: {ROOT / 'launch' / 'nav_sim.yaml'}")
    path = tmp_path / "navigate.yaml"
    path.write_text(launch)
    out = tmp_path / "nav.mcap"
    run = sojourn("launch", str(path), "--for", "240", "--arg", f"port={port}", "--arg", f"world={world}", "--arg", f"out={out}",
                  "--arg", f"maps={tmp_path / 'slam'}", "--arg", "waypoints=[{x: 6.0, y: 0.0}]",
                  "--arg", "exit_after_waypoints=true", timeout=300)
    assert "plugin 'navigator' exit 0" in run.stdout, run.stdout[-4000:]
    nav = NavRun.read(out)
    [goal] = nav.goals()
    assert goal.state == "succeeded", (goal, run.stdout[-3000:])
    assert goal.collisions == 0
    assert goal.miss_m < 0.4, goal            # where the rover truly is, not where it thinks it is
    assert goal.arrival_error_m < 0.15, goal
    # It went round the rock: the straight line runs through it.
    rock_xy = nav.map_from_world.apply(np.array([[ROCK[0], ROCK[1], 0.0]]))[0, :2]
    gap = np.hypot(*(nav.truth.positions[:, :2] - rock_xy).T).min() - ROCK[2] / 2
    assert gap > 0.2, f"passed {gap:.2f} m from the rock's edge"
    assert goal.path_m > 6.0 + 0.1
    # The time spent driving, from the status's phases: most of the goal's, never more.
    assert 0.5 * goal.time_s < goal.driving_s <= goal.time_s and goal.driving_speed >= goal.mean_speed
    body = [c for c in nav.collisions if c[3] == "body"]
    assert not body, body


NAVIGATION = ("navigation", "hazard_map", "planner", "navigator")


def test_no_navigation_plugin_subscribes_to_or_looks_up_the_ground_truth():
    """The navigation's inputs and every string in its code: no ground-truth key or truth frame is
    used, except to name them as forbidden (navigation.pose.FORBIDDEN_FRAMES) and refuse them."""
    from sojourn.core import registry
    for plugin in ("hazard_map", "planner", "navigator"):
        cls = registry.load(plugin)
        for name, spec in cls.inputs.items():
            assert "ground_truth" not in (spec.key or name) and "truth" not in (spec.key or name), (plugin, name)
    for folder in NAVIGATION:
        for source in (ROOT / "plugins" / folder).glob("*.py"):
            if source.name == "report.py":
                continue    # scoring after the run: it reads the truth on purpose, and nothing runs it live
            tree = ast.parse(source.read_text())
            for node in ast.walk(tree):
                if isinstance(node, ast.Constant) and isinstance(node.value, str):
                    text = node.value
                    if text in ("ground_truth", "base_link_truth"):
                        assert source.name == "pose.py", f"{source}: {text!r}"
