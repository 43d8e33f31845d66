"""The Martian world: its file, the seeded meshes, the keep-out areas, and the meshes as the
sensors (open3d) and the physics (dartpy) load them."""

from __future__ import annotations

import textwrap

import numpy as np
import open3d as o3d
import pytest

from sojourn.plugins.mars_world import (
    DEFAULT_WORLD, WorldConfig, WorldError, build_meshes, clear_distance, export_obj, export_urdf, height_at,
    load_world, raycasting_scene,
)

# A small world with one ellipsoidal rock (roughness 0), half buried, at a known place.
TINY = """
seed: 1
ground: {size: [40, 40], relief_m: 0.0, fine_cell_m: 1.0, coarse_cell_m: 10.0}
rock_field:
  rocks: []
  ring: {count: 0}
  overhangs: {count: 0}
  bury: 0.5
  placed: [{name: target, center: [5, 0], width_m: 2.0, height_m: 2.0, roughness: 0}]
clear: []
"""


def tiny_world(tmp_path, text: str = TINY):
    path = tmp_path / "tiny.yaml"
    path.write_text(textwrap.dedent(text).lstrip())
    return load_world(path)


@pytest.fixture(scope="module")
def default_world():
    cfg = load_world(DEFAULT_WORLD)
    return cfg, build_meshes(cfg)


def test_default_world_file_loads_with_the_thesis_physics(default_world):
    cfg, meshes = default_world
    assert cfg.gravity == (0.0, 0.0, -3.71) and cfg.friction == 1.0
    assert cfg.ground.size == (200.0, 200.0) and cfg.rock_field.size == (30.0, 25.0)
    names = [m.name for m in meshes]
    assert names[0] == "ground" and len(set(names)) == len(names)
    for prefix in ("ring_", "large_", "medium_", "small_", "overhang_"):
        assert any(n.startswith(prefix) for n in names), prefix
    for m in meshes:
        assert m.vertices.dtype == np.float64 and m.vertices.shape[1] == 3
        assert m.triangles.dtype == np.int32 and m.triangles.shape[1] == 3
        assert m.triangles.min() >= 0 and m.triangles.max() < len(m.vertices)
    ground = meshes[0].vertices
    assert np.allclose([ground[:, 0].min(), ground[:, 0].max()], [-100, 100])
    assert np.abs(ground[:, 2]).max() <= cfg.ground.relief_m


def test_a_bad_field_names_the_file_the_line_and_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("seed: 3\nground:\n  relief_m: -1\nrock_feild: {}\n")
    with pytest.raises(WorldError) as e:
        load_world(bad)
    msg = str(e.value)
    assert f"{bad}:3:3: ground.relief_m" in msg and f"{bad}:4:1: rock_feild" in msg
    with pytest.raises(WorldError, match="no such world file"):
        load_world(tmp_path / "missing.yaml")


def assert_seeded(cfg, meshes) -> None:
    """The same configuration gives the same meshes bit for bit; another seed, another relief and
    other rocks (also used by test_nav_worlds)."""
    again = build_meshes(WorldConfig.model_validate_json(cfg.model_dump_json()))
    assert [m.name for m in again] == [m.name for m in meshes]
    assert all(np.array_equal(a.vertices, b.vertices) and np.array_equal(a.triangles, b.triangles)
               for a, b in zip(again, meshes))
    other = build_meshes(cfg.model_copy(update={"seed": cfg.seed + 1}))
    assert not np.array_equal(other[0].vertices, meshes[0].vertices)  # the relief
    assert not np.array_equal(other[1].vertices, meshes[1].vertices)  # the rocks


def test_the_same_seed_gives_the_same_meshes_and_another_seed_others(default_world):
    assert_seeded(*default_world)


def test_no_rock_reaches_into_a_keep_out_area(default_world):
    cfg, meshes = default_world
    rocks = np.vstack([m.vertices for m in meshes[1:]])
    assert clear_distance(cfg, rocks[:, :2]).min() > 0
    # ... and the areas are the start pose and the whole figure-eight track.
    track = cfg.clear[1].centerline()
    assert np.allclose(track[0], 0) and np.allclose(track[-1], 0) and np.ptp(track[:, 0]) > 20
    assert clear_distance(cfg, track).max() == 0


def test_height_at_is_what_a_ray_cast_down_sees(default_world):
    cfg, meshes = default_world
    scene = raycasting_scene(meshes)
    rng = np.random.default_rng(0)
    xy = np.vstack([rng.uniform(-20, 20, (2000, 2)), rng.uniform(-99, 99, (500, 2))])  # fine and coarse grid
    rays = np.column_stack([xy, np.full(len(xy), 50.0), np.zeros((len(xy), 2)), -np.ones(len(xy))])
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    ground = hit["geometry_ids"].numpy() == 0  # not a rock
    assert ground.sum() > 2000
    z = 50.0 - hit["t_hit"].numpy()[ground]
    assert np.abs(z - height_at(cfg, xy[ground, 0], xy[ground, 1])).max() < 1e-4
    assert isinstance(height_at(cfg, 1.0, 2.0), float)


def test_a_ray_hits_a_known_rock_at_the_right_range(tmp_path):
    cfg = tiny_world(tmp_path)
    scene = raycasting_scene(build_meshes(cfg))
    # Sphere of radius 1 centred on the flat ground at (5, 0): from (0, 0, 0.2) along +x it is
    # met where its section at z = 0.2 is, 5 - sqrt(1 - 0.2²) away (the facets cost < 1 cm).
    rays = o3d.core.Tensor(np.array([[0, 0, 0.2, 1, 0, 0], [0, 0, 0.2, 0, 1, 0]], dtype=np.float32))
    t = scene.cast_rays(rays)["t_hit"].numpy()
    assert t[0] == pytest.approx(5 - np.sqrt(1 - 0.04), abs=0.01)
    assert np.isinf(t[1])


def test_obj_export_loads_back_into_open3d(tmp_path, default_world):
    _, meshes = default_world
    paths = export_obj(meshes[:3], tmp_path)
    assert [p.name for p in paths] == [f"{m.name}.obj" for m in meshes[:3]]
    for path, m in zip(paths, meshes):
        back = o3d.io.read_triangle_mesh(str(path))
        v, t = np.asarray(back.vertices), np.asarray(back.triangles)
        # open3d renumbers the vertices but keeps the faces in order; it parses in float32.
        assert len(v) == len(m.vertices) and len(t) == len(m.triangles)
        assert np.abs(v[t] - m.vertices[m.triangles]).max() < 1e-5


def test_dart_loads_the_world_urdf_and_a_ball_rests_on_ground_and_rock(tmp_path):
    dart = pytest.importorskip("dartpy")
    cfg = tiny_world(tmp_path)
    meshes = build_meshes(cfg)
    urdf = export_urdf(meshes, tmp_path / "export")  # the recipe of the world module's docstring
    loader = dart.utils.DartLoader()
    options = dart.utils.DartLoaderOptions()
    options.mDefaultRootJointType = dart.utils.DartLoaderRootJointType.FIXED
    loader.setOptions(options)
    terrain = loader.parseSkeleton(urdf.as_uri())
    body = terrain.getBodyNode(0)
    assert body.getNumShapeNodes() == 2 * len(meshes)  # a collision and a visual shape per mesh
    for i in range(body.getNumShapeNodes()):
        if (dynamics := body.getShapeNode(i).getDynamicsAspect()) is not None:  # collision shapes only
            dynamics.setFrictionCoeff(cfg.friction)
    world = dart.simulation.World()
    world.getConstraintSolver().setCollisionDetector(dart.collision.BulletCollisionDetector())
    world.setGravity(np.array(cfg.gravity))
    world.setTimeStep(0.001)
    world.addSkeleton(terrain)
    balls = []
    for x, y in ((-3.0, 2.0), (5.0, 0.0)):  # on open ground, and on top of the rock
        ball = dart.dynamics.Skeleton(f"ball_{len(balls)}")
        _, node = ball.createFreeJointAndBodyNodePair()
        shape = node.createShapeNode(dart.dynamics.SphereShape(0.1))
        shape.createCollisionAspect()
        shape.createDynamicsAspect()
        ball.setPositions([0, 0, 0, x, y, 1.5])
        world.addSkeleton(ball)
        balls.append(ball)
    for _ in range(1500):
        world.step()
    assert balls[0].getPositions()[5] == pytest.approx(height_at(cfg, -3.0, 2.0) + 0.1, abs=0.01)
    assert balls[1].getPositions()[5] == pytest.approx(1.0 + 0.1, abs=0.03)  # the rock's top is at z = 1
