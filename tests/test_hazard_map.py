"""The hazard map's stages on real depth frames: the depth camera's renderer ray cast into a mars_world
with a known rock and a mesa too steep to drive, the rover level on flat ground in front of them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sojourn.core.transforms import RigidTransform
from sojourn.plugins.depth_camera import OPTICAL_FROM_LINK, DepthCamera, DepthRenderer
from sojourn.plugins.hazard_map.grid import CostConfig, HazardGrid
from sojourn.plugins.hazard_map.terrain import TerrainConfig, analyse, bin_points
from sojourn.plugins.mars_world import build_meshes, raycasting_scene
from sojourn.plugins.mars_world.world import WorldConfig
from sojourn.plugins.navigation.costmap import INSCRIBED, LETHAL, UNKNOWN, GridGeometry

ROCK = (3.0, 0.6)          # a 0.6 m rock, 0.4 m tall before burying: about 0.3 m above the ground
MESA = (6.5, -3.0)


def _world() -> WorldConfig:
    return WorldConfig.model_validate({
        "seed": 3,
        "ground": {"size": [40, 40], "relief_m": 0.0, "fine_cell_m": 0.1, "fine_margin_m": 2,
                   "features": [{"kind": "mesa", "center": list(MESA), "top": [2, 2], "height_m": 1.0,
                                 "flank_deg": 35}]},
        "rock_field": {"center": [4, 0], "size": [10, 10], "rocks": [], "ring": {"count": 0},
                       "overhangs": {"count": 0},
                       "placed": [{"name": "target", "center": list(ROCK), "width_m": 0.6, "height_m": 0.4,
                                   "roughness": 0.0}]},
        "clear": [],
    })


@pytest.fixture(scope="module")
def mapped():
    """A HazardGrid fed three depth frames taken from (0, 0) looking at the rock and the mesa."""
    world = _world()
    camera = DepthCamera.Params(width=320, height=180, seed=1)
    renderer = DepthRenderer(raycasting_scene(build_meshes(world)), camera)
    geometry = GridGeometry.centred(0, 0, 20, 0.1)
    grid = HazardGrid(geometry, CostConfig())
    base_from_optical = renderer.mount @ OPTICAL_FROM_LINK
    for x, yaw in ((0.0, 0.0), (0.5, -0.35), (1.0, 0.1)):
        base = RigidTransform.from_xyz_yaw(x, 0.0, 0.065, yaw)       # wheel centres above flat ground
        _, points = renderer.render(base)
        # The map is the world here, as a perfect SLAM would make it; the planar estimate puts
        # base_link at z = 0, so heights are relative to the wheel centres, as on the rover.
        planar = RigidTransform.from_xyz_yaw(x, 0.0, 0.0, yaw)
        sensor = planar @ base_from_optical
        in_map = sensor.apply(points.astype(np.float64))
        cells = bin_points(in_map, tuple(sensor.translation[:2]), geometry, 8.0, 2)
        grid.insert_terrain(analyse(cells, geometry, TerrainConfig()))
    return grid, grid.costs(), geometry


def _at(grid, geometry, values, x, y):
    r, c = geometry.to_cell(x, y)
    return values[int(r), int(c)]


def test_a_known_rock_is_lethal_and_the_ground_round_it_free(mapped):
    grid, costs, g = mapped
    lethal = grid.lethal()
    # Cells on the rock's near half (the camera sees its face and top) are lethal.
    r, c = g.to_cell(ROCK[0] - 0.15, ROCK[1])
    assert lethal[int(r), int(c)], grid.layers["height"][int(r), int(c)]
    assert _at(grid, g, costs, ROCK[0] - 0.15, ROCK[1]) == LETHAL
    # Within the rover's turning radius of it: inscribed (its centre must not go there).
    assert _at(grid, g, costs, ROCK[0] - 0.55, ROCK[1]) >= INSCRIBED
    # Flat ground 1.5 m to either side of the rock and ahead of the rover: seen, cheap.
    for x, y in ((ROCK[0], ROCK[1] - 1.5), (2.0, -1.0), (1.5, 0.0)):
        cost = _at(grid, g, costs, x, y)
        assert cost != UNKNOWN and cost < 30, (x, y, cost)
    # Heights: the rock stands about 0.3 m above the ground plane, the flat ground ~0.
    assert 0.15 < np.nanmax(grid.layers["height"][int(r) - 3:int(r) + 4, int(c) - 3:int(c) + 6]) < 0.45
    assert abs(_at(grid, g, grid.layers["height"], 2.0, -1.0)) < 0.03


def test_a_slope_above_the_limit_is_lethal(mapped):
    grid, costs, g = mapped
    # The mesa's 35° flank facing the rover (its foot is 1 m + 1.43 m from the centre), 0.4 m up
    # from the foot: within the trusted range of the last frame.
    flank = (MESA[0] - 1.0 - 1.0, MESA[1])
    slope = grid.layers["slope"]
    r, c = g.to_cell(*flank)
    window = slope[int(r) - 2:int(r) + 3, int(c) - 2:int(c) + 3]
    assert np.nanmedian(window) > 25, window
    assert _at(grid, g, costs, *flank) == LETHAL
    # The ground in front of it is flat and free.
    front = (MESA[0] - 3.3, MESA[1] + 0.8)
    assert _at(grid, g, grid.layers["slope"], *front) < 5
    assert _at(grid, g, costs, *front) < INSCRIBED


def test_unseen_ground_is_unknown_and_costs_follow_the_conventions(mapped):
    grid, costs, g = mapped
    assert _at(grid, g, costs, -5.0, 0.0) == UNKNOWN             # behind the camera
    assert costs.dtype == np.int8 and costs.min() >= UNKNOWN and costs.max() <= LETHAL


def test_lidar_hits_are_lethal_unless_the_camera_saw_ground_there():
    g = GridGeometry.centred(0, 0, 10, 0.1)
    grid = HazardGrid(g, CostConfig())
    hits = np.array([[2.0, 0.0], [2.0, 1.0]])
    grid.insert_scan((0.0, 0.0), hits, hits * 0.9)
    assert grid.lethal()[tuple(int(v) for v in g.to_cell(2.0, 0.0))]
    # The camera saw the second hit's cell as smooth ground from 1.5 m: that hit was the scan
    # plane meeting rising ground, which the terrain layers judge.
    r, c = (int(v) for v in g.to_cell(2.0, 1.0))
    for name, value in (("height", 0.0), ("step", 0.01), ("slope", 8.0), ("roughness", 0.0), ("range_m", 1.5)):
        grid.layers[name][r, c] = value
    assert not grid.lethal()[r, c]
    # A hit beyond the LiDAR's trusted range (the scan plane pitched into the ground far ahead) is
    # worth a detour, not a wall.
    grid.insert_scan((0.0, 0.0), np.array([[-4.0, -3.5]]), np.array([[-3.8, -3.3]]))
    far = tuple(int(v) for v in g.to_cell(-4.0, -3.5))
    assert not grid.lethal()[far] and grid.costs()[far] == CostConfig().far_hazard_cost
    # Beams through a cell wear its evidence away (a rock that was never there).
    for _ in range(4):
        grid.insert_scan((0.0, 0.0), np.empty((0, 2)), np.array([[3.0, 0.0]]))
    assert not grid.lethal()[tuple(int(v) for v in g.to_cell(2.0, 0.0))]


def test_the_window_follows_the_rover_and_reanchoring_moves_what_was_seen():
    g = GridGeometry.centred(0, 0, 10, 0.1)
    grid = HazardGrid(g, CostConfig())
    r, c = (int(v) for v in g.to_cell(1.0, 1.0))
    grid.lidar[r, c] = 6
    # A loop closure moved the map by 0.5 m along y and turned it 90° about the origin: the cell
    # whose centre was at (x, y) is now at (-y, x + 0.5).
    grid.reanchor(RigidTransform.from_pose2d(0.0, 0.5, math.pi / 2))
    x, y = g.to_point(r, c)
    assert grid.lidar[tuple(int(v) for v in g.to_cell(-y, x + 0.5))] == 6
    assert grid.lidar[r, c] == 0 and (grid.lidar > 0).sum() == 1
    assert not grid.follow(2.4, 0.0)                  # within a quarter of the window: stays
    assert grid.follow(2.6, 0.0)
    g2 = grid.geometry
    assert g2.origin_x > g.origin_x
    assert grid.lidar[tuple(int(v) for v in g2.to_cell(-y, x + 0.5))] == 6


def test_a_tilted_rover_sees_level_ground_level_once_its_estimate_carries_the_tilt():
    """The rover pitched 15° nose up (its front wheels on a rock) looking at flat ground: placed by a
    planar estimate the ground reads as a 15° slope; placed by an estimate with the IMU's roll and
    pitch on odom → base_link (wheel_odometry's tilt), level."""
    from sojourn.core.transforms import quat_from_rpy

    world = _world()
    renderer = DepthRenderer(raycasting_scene(build_meshes(world)), DepthCamera.Params(width=320, height=180, seed=2))
    base_from_optical = renderer.mount @ OPTICAL_FROM_LINK
    yaw = math.pi / 2                                               # facing +y: flat ground, no rock
    tilted = RigidTransform(np.array([0.0, -4.0, 0.2]), quat_from_rpy(0.0, -math.radians(15), yaw))
    _, points = renderer.render(tilted)

    def slope_ahead(base: RigidTransform) -> float:
        geometry = GridGeometry.centred(0, -4, 12, 0.1)
        sensor = base @ base_from_optical
        cells = bin_points(sensor.apply(points.astype(np.float64)), tuple(sensor.translation[:2]), geometry, 8.0, 2)
        terrain = analyse(cells, geometry, TerrainConfig())
        grid = HazardGrid(geometry, CostConfig())
        grid.insert_terrain(terrain)
        r0, c = geometry.to_cell(0.0, -2.5)
        r1, _ = geometry.to_cell(0.0, -1.0)
        window = grid.layers["slope"][int(min(r0, r1)):int(max(r0, r1)) + 1, int(c) - 5:int(c) + 6]
        return float(np.nanmedian(window))

    planar = RigidTransform(np.array([0.0, -4.0, 0.2]), quat_from_rpy(0.0, 0.0, yaw))
    assert slope_ahead(planar) > 10                                 # the tilt read as terrain
    assert slope_ahead(tilted) < 3                                  # level
