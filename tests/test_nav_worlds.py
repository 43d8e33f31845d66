"""The navigation test worlds (plugins/mars_world/worlds/nav_*.yaml): rocks after Golombek & Rapp's
size-frequency model, a crater and a mesa in the relief, and the ground truth benchmarks score
against (plugins/mars_world/truth.py)."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
from scipy.integrate import quad

from sojourn.plugins.mars_world import (
    DEFAULT_WORLD, Mesh, WorldError, WorldTruth, build_meshes, clearance_at, export_urdf, height_at,
    load_world, obstacle_grid, rock_footprints, segment_blocked,
)
from sojourn.plugins.mars_world.world import Crater, Mesa, SizeFrequency
from test_mars_world import assert_seeded

WORLDS = DEFAULT_WORLD.parent
NAMES = ("sparse", "moderate", "dense")


@pytest.fixture(scope="module")
def nav():
    """name → (cfg, meshes, WorldTruth), each world built once for the module."""
    out = {}
    for name in NAMES:
        cfg = load_world(WORLDS / f"nav_{name}.yaml")
        meshes = build_meshes(cfg)
        out[name] = cfg, meshes, WorldTruth(cfg, meshes)
    return out


# One ellipsoidal rock (roughness 0), a sphere of radius 1 half buried in flat ground at (5, 2):
# its top is at z = 1 and its outline above a climb height c a circle of radius √(1 − c²).
TINY = """
seed: 1
ground: {size: [40, 40], relief_m: 0.0, fine_cell_m: 0.5, coarse_cell_m: 10.0}
rock_field:
  rocks: []
  ring: {count: 0}
  overhangs: {count: 0}
  bury: 0.5
  placed: [{name: target, center: [5, 2], width_m: 2.0, height_m: 2.0, roughness: 0}]
clear: []
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("tiny") / "tiny.yaml"
    path.write_text(textwrap.dedent(TINY).lstrip())
    cfg = load_world(path)
    return cfg, build_meshes(cfg)


def rocks_of(meshes):
    return [m for m in meshes if m.name != "ground"]


# -- the size-frequency model ----------------------------------------------------------------------

def test_the_model_s_count_is_the_integral_of_its_density_and_its_draws_follow_it():
    sf = SizeFrequency(k=0.1, d_min_m=0.35, d_max_m=5.0)
    assert sf.q == pytest.approx(1.79 + 0.152 / 0.1)
    numeric, _ = quad(sf.number_density, 0.35, 5.0, limit=200)
    assert sf.expected_count(1.0) == pytest.approx(numeric, rel=1e-8)
    # -dF/dD · 4/(πD²) is n(D): the area the density covers is F(d_min) - F(d_max).
    area, _ = quad(lambda d: sf.number_density(d) * math.pi * d * d / 4, 0.35, 5.0, limit=200)
    assert area == pytest.approx(sf.covered_fraction(0.35) - sf.covered_fraction(5.0), rel=1e-8)
    d = sf.draw(np.random.default_rng(0), 20_000)
    assert np.all(np.diff(d) <= 0) and d.min() >= 0.35 and d.max() <= 5.0   # largest first
    expected = sf.expected_count(20_000)
    assert abs(len(d) - expected) < 4 * math.sqrt(expected)
    for x in (0.5, 0.8, 1.5):  # the share at least x across, against the model's
        share = quad(sf.number_density, x, 5.0)[0] / quad(sf.number_density, 0.35, 5.0)[0]
        assert np.mean(d >= x) == pytest.approx(share, abs=4 * math.sqrt(share / len(d)) + 1e-3)


@pytest.mark.parametrize("name", NAMES)
def test_the_worlds_rock_counts_and_cover_match_golombek(nav, name):
    cfg, meshes, truth = nav[name]
    sf, field = cfg.rock_field.size_frequency, cfg.rock_field
    area = field.size[0] * field.size[1]
    assert area >= 60 * 60 and field.ring.count == 0 and field.overhangs.count == 0 and not field.rocks
    expected = sf.expected_count(area)
    rocks = rocks_of(meshes)
    # Poisson about the expected count; a few may find no room (2 % allowed).
    assert expected - 4 * math.sqrt(expected) - 0.02 * expected <= len(rocks) <= expected + 4 * math.sqrt(expected)
    assert all(m.name.startswith(f"{sf.name}_") for m in rocks)
    # The area the rocks cover seen from above (their whole outline: any climb height below the
    # ground) against F_k(d_min) - F_k(d_max): its spread between seeds is about 5 %.
    res, margin = 0.05, 3.0
    lo = np.array(field.center) - np.array(field.size) / 2 - margin
    covered = truth.rock_grid(lo, np.array(field.size) + 2 * margin, res, climb_height_m=-100).sum() * res * res
    model = sf.covered_fraction(sf.d_min_m) - sf.covered_fraction(sf.d_max_m)
    assert covered / area == pytest.approx(model, rel=0.15)
    # Small rocks are light: 80 triangles below lod_m[0].
    fp = truth.footprints()
    small = fp.radius < 0.2
    assert small.any() and all(len(m.triangles) == 80 for m, s in zip(rocks, small) if s)


def test_densities_rise_from_sparse_to_dense(nav):
    counts = [len(rocks_of(nav[n][1])) for n in NAMES]
    cover = [nav[n][2].rock_grid((-30, -30), (60, 60), 0.1, 0.05).mean() for n in NAMES]
    assert counts[0] < counts[1] < counts[2] and cover[0] < cover[1] < cover[2]
    assert [nav[n][0].rock_field.size_frequency.k for n in NAMES] == [0.05, 0.10, 0.20]


def test_the_same_seed_gives_the_same_meshes_and_another_seed_others(nav):
    cfg, meshes, _ = nav["sparse"]
    assert_seeded(cfg, meshes)


def test_a_world_without_the_new_fields_dumps_as_before():
    # The simulator's cache is keyed by the JSON of the configuration.
    dump = load_world(DEFAULT_WORLD).model_dump()
    assert "features" not in dump["ground"] and "size_frequency" not in dump["rock_field"]


# -- the relief features ---------------------------------------------------------------------------

def slope_deg(cfg, x, y, h=0.05):
    gx = (height_at(cfg, x + h, y) - height_at(cfg, x - h, y)) / (2 * h)
    gy = (height_at(cfg, x, y + h) - height_at(cfg, x, y - h)) / (2 * h)
    return np.degrees(np.arctan(np.hypot(gx, gy)))


@pytest.mark.parametrize("name", NAMES)
def test_the_crater_wall_and_the_mesa_flank_are_too_steep_and_the_rest_is_not(nav, name):
    cfg = nav[name][0]
    crater = next(f for f in cfg.ground.features if isinstance(f, Crater))
    mesa = next(f for f in cfg.ground.features if isinstance(f, Mesa))
    c, R = np.array(crater.center), crater.radius_m
    for bearing in np.radians([0, 100, 200, 300]):   # every way down into the crater
        u = np.array([math.cos(bearing), math.sin(bearing)])
        wall = c + np.linspace(0.5 * R, 0.99 * R, 50)[:, None] * u
        assert slope_deg(cfg, *wall.T).max() >= 25
        floor = c + np.linspace(0, 0.3 * R, 10)[:, None] * u
        assert slope_deg(cfg, *floor.T).max() < 10
        assert height_at(cfg, *c) < height_at(cfg, *(c + R * u)) - crater.depth_m
    # Across the mesa's long side, from the top's centre outwards.
    yaw = math.radians(mesa.yaw_deg)
    u = np.array([-math.sin(yaw), math.cos(yaw)])
    run = mesa.height_m / math.tan(math.radians(mesa.flank_deg))
    s = mesa.top[1] / 2 + np.linspace(0.1, 0.9, 20) * run
    flank = slope_deg(cfg, *(np.array(mesa.center) + s[:, None] * u).T)
    assert np.all(flank > mesa.flank_deg - 2) and mesa.flank_deg >= 30
    assert slope_deg(cfg, *mesa.center) < 10
    assert height_at(cfg, *mesa.center) > mesa.height_m - cfg.ground.relief_m
    # Elsewhere: gentle and within the relief's amplitude.
    xy = np.random.default_rng(0).uniform(-30, 30, (5000, 2))
    ext = [f.extent() for f in cfg.ground.features]
    away = ~np.any([(xy[:, 0] > e[0] - 1) & (xy[:, 0] < e[1] + 1) & (xy[:, 1] > e[2] - 1) & (xy[:, 1] < e[3] + 1)
                    for e in ext], axis=0)
    assert away.sum() > 2000
    assert slope_deg(cfg, *xy[away].T).max() < 8
    assert np.abs(height_at(cfg, *xy[away].T)).max() <= cfg.ground.relief_m <= 0.15


def test_the_fine_grid_covers_the_field_and_the_features(nav):
    cfg, meshes, _ = nav["moderate"]
    v = meshes[0].vertices
    xs, ys = np.unique(v[:, 0]), np.unique(v[:, 1])
    lo = min([-30 - cfg.ground.fine_margin_m] + [e[0] for e in (f.extent() for f in cfg.ground.features)])
    hi = max([30 + cfg.ground.fine_margin_m] + [e[1] for e in (f.extent() for f in cfg.ground.features)])
    inside = xs[(xs >= lo) & (xs <= hi)]
    assert np.allclose(np.diff(inside), cfg.ground.fine_cell_m) and inside[0] <= -30 and inside[-1] >= 30
    assert np.allclose(np.diff(ys[(ys >= -30) & (ys <= 30)]), cfg.ground.fine_cell_m)


def test_height_at_is_the_mesh_over_the_crater(nav):
    o3d = pytest.importorskip("open3d")
    from sojourn.plugins.mars_world import raycasting_scene
    cfg, meshes, _ = nav["sparse"]
    crater = next(f for f in cfg.ground.features if isinstance(f, Crater))
    scene = raycasting_scene(meshes[:1])
    xy = np.array(crater.center) + np.random.default_rng(1).uniform(-8, 8, (2000, 2))
    rays = np.column_stack([xy, np.full(len(xy), 20.0), np.zeros((len(xy), 2)), -np.ones(len(xy))])
    z = 20.0 - scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    assert np.abs(z - height_at(cfg, *xy.T)).max() < 1e-4


# -- ground truth ----------------------------------------------------------------------------------

def test_footprints_and_the_grid_s_layout_on_a_known_rock(tiny):
    cfg, meshes = tiny
    fp = rock_footprints(cfg, meshes)
    assert list(fp.name) == ["target"] and len(fp) == 1
    assert (fp.x[0], fp.y[0]) == pytest.approx((5, 2), abs=1e-6)
    assert fp.radius[0] == pytest.approx(1.0, abs=1e-6) and fp.height[0] == pytest.approx(1.0, abs=1e-6)
    # ROS layout: rows are y, columns x; the rock at (5, 2) is row 4, column 10 at 0.5 m.
    grid = obstacle_grid(cfg, (0, 0), (10, 6), 0.5, climb_height_m=0.2, max_slope_deg=20, meshes=meshes)
    assert grid.shape == (12, 20) and grid.dtype == bool
    assert grid[4, 10] and not grid[10, 4] and not grid[4, 2]
    # The outline above 0.2 m is a disc of radius √(1 − 0.2²) = 0.98 (a cell's centre in it is blocked).
    rows, cols = np.nonzero(grid)
    centres = np.column_stack([(cols + 0.5) * 0.5, (rows + 0.5) * 0.5])
    assert np.hypot(*(centres - (5, 2)).T).max() < 0.98
    assert grid.sum() == 12          # the centres within 0.98 m of (5, 2) on this grid
    # Too tall to count as an obstacle at a climb height above its top.
    assert not obstacle_grid(cfg, (0, 0), (10, 6), 0.5, 1.2, 20, meshes=meshes).any()


def test_clearance_and_segments_against_a_known_rock(tiny):
    cfg, meshes = tiny
    truth = WorldTruth(cfg, meshes)
    edge = math.sqrt(1 - 0.2**2)
    d = truth.clearance_at([[8, 2], [5, 5], [5, 2], [5.5, 2.1]], climb_height_m=0.2)
    # The icosphere's facets lie up to 4 mm inside the sphere.
    assert d == pytest.approx([3 - edge, 3 - edge, 0, 0], abs=0.01)
    assert isinstance(clearance_at(cfg, (8.0, 2.0), 0.2, meshes=meshes), float)
    assert math.isinf(truth.clearance_at((0, 0), climb_height_m=1.5))
    assert truth.segment_blocked((0, 2), (10, 2), 0.0, 0.2)                  # through it
    assert not truth.segment_blocked((0, 5), (10, 5), 0.5, 0.2)              # 2 m beside it
    assert truth.segment_blocked((0, 3.3), (10, 3.3), 0.5, 0.2)              # 0.32 m from its outline ...
    assert not truth.segment_blocked((0, 3.3), (10, 3.3), 0.2, 0.2)          # ... with 0.5 m but not 0.2 m
    assert not truth.segment_blocked((0, 2), (3.5, 2), 0.3, 0.2)             # ends 0.5 m short of it
    many = segment_blocked(cfg, [[0, 2], [0, 5]], [[10, 2], [10, 5]], 0.3, 0.2, meshes=meshes)
    assert many.tolist() == [True, False]


def test_obstacle_grid_clearance_and_segments_on_a_navigation_world(nav):
    cfg, meshes, truth = nav["moderate"]
    climb, res = 0.1, 0.1
    fp = truth.footprints()
    grid = truth.obstacle_grid((-30, -30), (60, 60), res, climb, max_slope_deg=20)
    assert grid.shape == (600, 600)

    def cell(x, y):
        return grid[int((y + 30) // res), int((x + 30) // res)]

    inside = (np.abs(fp.x) < 29) & (np.abs(fp.y) < 29)
    for i in np.flatnonzero(inside & (fp.height > 0.2))[:20]:   # tall rocks: blocked at their centre
        assert cell(fp.x[i], fp.y[i]), fp.name[i]
    xy = np.random.default_rng(2).uniform(-29, 29, (4000, 2))
    flat = ~np.any([(xy[:, 0] > e[0]) & (xy[:, 0] < e[1]) & (xy[:, 1] > e[2]) & (xy[:, 1] < e[3])
                    for e in (f.extent() for f in cfg.ground.features)], axis=0)
    free = xy[flat & (truth.clearance_at(xy, climb) > 1.0)]
    assert len(free) > 100 and not any(cell(x, y) for x, y in free)
    # The rover's start circle is clear.
    assert truth.clearance_at((0.0, 0.0), climb) > 1.5 and not grid[295:305, 295:305].any()
    # Steep ground is blocked where no rock is: the crater's wall.
    crater = next(f for f in cfg.ground.features if isinstance(f, Crater))
    walls = np.array(crater.center) + 0.95 * crater.radius_m * np.array([[1, 0], [0, 1], [-1, 0], [0, -1]])
    rocks_only = truth.rock_grid((-30, -30), (60, 60), res, climb)
    assert all(cell(*w) for w in walls) and any(truth.clearance_at(w, climb) > 0.5 for w in walls)
    # A straight line through a tall rock's centre is blocked; one from a clear point, 1 m long
    # and kept 0.3 m from every rock, is not.
    i = int(np.flatnonzero(inside & (fp.height > 0.2))[0])
    assert segment_blocked(cfg, (fp.x[i] - 3, fp.y[i]), (fp.x[i] + 3, fp.y[i]), 0.3, climb, meshes=meshes)
    p = free[0]
    assert not truth.segment_blocked(p, p + (0.5, 0.5), 0.3, climb)
    # The exact clearance agrees with the grid: zero exactly where a cell's centre is blocked.
    rows, cols = np.random.default_rng(3).integers(0, 600, (2, 3000))
    centres = np.column_stack([-30 + (cols + 0.5) * res, -30 + (rows + 0.5) * res])
    assert np.array_equal(truth.clearance_at(centres, climb) == 0, rocks_only[rows, cols])


def test_a_malformed_feature_names_the_file_and_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(textwrap.dedent("""\
        ground:
          features:
            - {kind: crater, center: [0, 0], radius_m: 5, depth_m: -1, rim_height_m: 0.2, rim_width_m: 2}
            - {kind: volcano, center: [0, 0]}
            - {kind: mesa, center: [1, 2], height_m: 1, flank_deg: 95}
        rock_field:
          size_frequency: {k: 0.1, d_min_m: 1.0, d_max_m: 0.5}
        """))
    with pytest.raises(WorldError) as e:
        load_world(bad)
    msg = str(e.value)
    assert f"{bad}:3:7: ground.features[0].crater.depth_m" in msg
    assert f"{bad}:4:7: ground.features[1]" in msg and "volcano" in msg
    assert f"{bad}:5:7: ground.features[2].mesa.flank_deg" in msg
    assert f"{bad}:7:3: rock_field.size_frequency" in msg and "d_max_m must exceed d_min_m" in msg


def test_the_rocks_can_collide_as_one_mesh_per_tile(tiny, tmp_path):
    cfg, meshes = tiny
    rock = meshes[1]
    other = Mesh("other", rock.vertices + (-12.0, 0.0, 0.0), rock.triangles)   # at (-7, 2): the next tile
    world = [*meshes, other]
    plain = export_urdf(world, tmp_path / "plain").read_text()
    assert plain.count("<collision>") == plain.count("<visual>") == 3
    tiled = export_urdf(world, tmp_path / "tiled", collision_tile_m=10.0).read_text()
    assert tiled.count("<visual>") == 3 and tiled.count("<collision>") == 3      # ground and two tiles
    for name in ("ground", "rocks_0_0", "rocks_-1_0"):
        assert f'<collision><geometry><mesh filename="./{name}.obj"/>' in tiled
    faces = [line for line in (tmp_path / "tiled" / "rocks_0_0.obj").read_text().splitlines() if line.startswith("f ")]
    assert len(faces) == len(rock.triangles)
    dart = pytest.importorskip("dartpy")
    loader = dart.utils.DartLoader()
    terrain = loader.parseSkeleton((tmp_path / "tiled" / "world.urdf").as_uri())
    assert terrain.getBodyNode(0).getNumShapeNodes() == 6
