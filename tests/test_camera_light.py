"""The stereo camera's light and sensor: the sun's place over a sol, cast shadows (rocks' and the
rover's own), sand's faint texture, auto-exposure, and shot and read noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from test_mars_world import tiny_world
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.depth_camera import cast_pinhole
from sojourn.plugins.mars_world import build_meshes, raycasting_scene, sun
from sojourn.plugins.mars_world.world import Light, Surface
from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer, albedo, ground_albedo, sand_cover
from sojourn.plugins.stereo_camera.exposure import AutoExposure, Exposure

IDEAL = Exposure(auto=False, full_well_e=None, read_noise_dn=0.0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    cfg = tiny_world(tmp_path_factory.mktemp("world"))
    return cfg, raycasting_scene(build_meshes(cfg))


def test_the_sun_stands_where_spherical_astronomy_puts_it():
    # Noon at the equinox: due south, 90° − latitude up; at the equator, overhead.
    assert sun.horizon(Light(latitude_deg=18.4, local_time_h=12), 0) == pytest.approx((71.6, 180.0))
    assert sun.horizon(Light(latitude_deg=0.0, local_time_h=12), 0)[0] == pytest.approx(90.0)
    # It rises in the east at 6:00 and sets in the west at 18:00 at the equinox, anywhere.
    assert sun.horizon(Light(latitude_deg=40, local_time_h=6), 0) == pytest.approx((0.0, 90.0), abs=1e-9)
    assert sun.horizon(Light(latitude_deg=-30, local_time_h=18), 0) == pytest.approx((0.0, 270.0), abs=1e-9)
    # The run's time moves it on, a Mars hour (3699 s) for 15° of hour angle; `fixed` holds it.
    light = Light()
    assert sun.horizon(light, 2 * sun.HOUR_S) == pytest.approx(sun.horizon(Light(local_time_h=18.0), 0))
    assert sun.horizon(light.model_copy(update={"fixed": True}), 3600) == sun.horizon(light, 0)
    assert sun.horizon(light, 1800)[0] < sun.horizon(light, 0)[0]           # the afternoon sun sinks
    d = sun.direction(30.0, 90.0)                                            # east, 30° up
    assert d == pytest.approx([math.cos(math.radians(30)), 0.0, 0.5])


def _ground_pixels(renderer, pose, scene):
    hits = cast_pinhole(scene, pose @ renderer.base_from_optical["left"], renderer.rays)
    return hits


def test_a_rock_casts_its_shadow_away_from_the_sun(tiny):
    cfg, scene = tiny          # a 2 m sphere, half buried, at (5, 0) on flat ground
    # The sun in the west, 30° up, behind the rock; the camera east of it, looking west at its shadow.
    params = StereoCamera.Params(sun_azimuth_deg=270, sun_elevation_deg=30, exposure=IDEAL, tilt_deg=10,
                                 rover_shadow_box=None)
    cam = StereoRenderer(scene, params, cfg)
    pose = RigidTransform.from_xyz_yaw(8.0, 0.0, 0.065, math.pi)
    image = cam.render(pose)["left"].astype(float)
    flat = StereoRenderer(scene, params.model_copy(update={"shadows": False}), cfg).render(pose)["left"].astype(float)
    hits = _ground_pixels(cam, pose, scene)
    ground = hits["ids"] == 0
    x, y = hits["points"][..., 0], hits["points"][..., 1]
    # The sphere's shadow on the ground is the ellipse ((x − 5) / 2)² + y² ≤ 1 (radius 1, its centre
    # on the ground, the sun 30° up: 1 / sin 30° along the sun's azimuth): in it, and beside it.
    behind = ground & (x > 6.1) & (x < 6.6) & (np.abs(y) < 0.4)
    beside = ground & (x > 6.1) & (x < 6.6) & (np.abs(y) > 1.0) & (np.abs(y) < 1.4)
    assert behind.sum() > 200 and beside.sum() > 200
    assert image[behind].mean() < 0.6 * image[beside].mean()
    # Only the sky lights the shadow: without shadows the same pixels are sunlit.
    assert flat[behind].mean() > 1.5 * image[behind].mean()
    assert np.array_equal(image[beside], flat[beside])


def test_the_rover_shades_the_ground_ahead_when_the_sun_is_behind_it(tiny):
    cfg, scene = tiny
    pose = RigidTransform.from_xyz_yaw(-5.0, 0.0, 0.065, 0.0)                # facing east, away from the rock
    low_west = dict(sun_azimuth_deg=270, sun_elevation_deg=20, exposure=IDEAL)
    with_rover = StereoRenderer(scene, StereoCamera.Params(**low_west), cfg).render(pose)["left"].astype(float)
    without = StereoRenderer(scene, StereoCamera.Params(**low_west, rover_shadow_box=None), cfg).render(pose)["left"]
    bottom = slice(350, 400)
    assert with_rover[bottom].mean() < 0.6 * without[bottom].astype(float).mean()
    # The sun ahead: the rover's shadow falls behind it, out of view.
    ahead = dict(sun_azimuth_deg=90, sun_elevation_deg=20, exposure=IDEAL)
    a = StereoRenderer(scene, StereoCamera.Params(**ahead), cfg).render(pose)["left"]
    b = StereoRenderer(scene, StereoCamera.Params(**ahead, rover_shadow_box=None), cfg).render(pose)["left"]
    assert np.array_equal(a, b)


def test_sand_covers_its_share_of_the_ground_with_faint_texture():
    pts = np.random.default_rng(3).uniform(-300, 300, (100_000, 3))
    for fraction in (0.1, 0.25, 0.5):
        cover = sand_cover(pts, Surface(sand_fraction=fraction))
        assert (cover > 0.5).mean() == pytest.approx(fraction, abs=0.03)
    surface = Surface()
    cover = sand_cover(pts, surface)
    a = ground_albedo(pts, surface)
    soil = albedo(pts)
    sand, bare = cover == 1.0, cover == 0.0
    assert a[sand].std() == pytest.approx(surface.sand_contrast * soil[sand].std(), rel=1e-3)
    assert surface.sand_contrast < 1
    assert a[sand].mean() == pytest.approx(surface.sand_albedo, abs=0.02)
    assert np.array_equal(a[bare], soil[bare])
    # Patches, not salt: neighbours 5 cm apart are almost always alike.
    near = sand_cover(pts + [0.05, 0.0, 0.0], surface)
    assert ((cover > 0.5) == (near > 0.5)).mean() > 0.99
    assert not sand_cover(pts, Surface(sand_fraction=0.0)).any()


def test_auto_exposure_brings_a_dark_scene_to_the_target_grey_over_frames():
    cfg = Exposure(full_well_e=None, read_noise_dn=0.0)
    ae = AutoExposure(cfg)
    rng = np.random.default_rng(0)
    bright = np.full((40, 40), 0.4, np.float32)
    first = ae.image(bright, ae.meter(bright), rng)
    assert first.mean() == pytest.approx(cfg.target_grey, abs=0.6)         # the first frame starts right
    dark = bright / 4                                                       # into a shadow
    means = [ae.image(dark, ae.meter(dark), rng).mean() for _ in range(12)]
    assert means[0] < 0.6 * cfg.target_grey                                 # a step behind at first
    assert all(b > a for a, b in zip(means[:6], means[1:7]))                # then climbing back
    assert means[-1] == pytest.approx(cfg.target_grey, abs=1.0)
    # Night: the gain stops at its largest.
    black = np.zeros((40, 40), np.float32)
    for _ in range(30):
        ae.meter(black)
    assert ae.gain == pytest.approx(cfg.max_gain)
    # Fixed exposure: the gain given, whatever the scene.
    assert AutoExposure(IDEAL.model_copy(update={"gain": 2.0})).meter(dark) == 2.0


def test_shot_noise_grows_with_the_grey_level_and_read_noise_stays():
    cfg = Exposure(auto=False, gain=1.0, full_well_e=8000.0, read_noise_dn=1.0)
    ae, rng = AutoExposure(cfg), np.random.default_rng(1)
    for level in (0.1, 0.6):
        grey = 255 * level
        image = ae.image(np.full((300, 300), level, np.float32), 1.0, rng).astype(float)
        want = math.sqrt(grey * 255 / 8000 + 1.0 + 1 / 12)                  # shot, read, rounding
        assert image.std() == pytest.approx(want, rel=0.06), level
        assert image.mean() == pytest.approx(grey, abs=0.1)
    saturated = ae.image(np.full((10, 10), 2.0, np.float32), 1.0, rng)
    assert np.all(saturated == 255)


def test_a_pair_shares_one_exposure_and_the_sun_moves_over_the_run(tiny):
    cfg, scene = tiny
    cam = StereoRenderer(scene, StereoCamera.Params(), cfg)
    pose = RigidTransform.from_xyz_yaw(0.0, 0.0, 0.065, 0.0)
    early = cam.sun_at(10_000_000_000)             # the first frame: the world's local time
    later = cam.sun_at(10_000_000_000 + int(1800e9))
    assert math.degrees(math.asin(early[2])) == pytest.approx(sun.horizon(cfg.light, 0)[0])
    assert later[2] < early[2]
    pinned = StereoRenderer(scene, StereoCamera.Params(sun_azimuth_deg=0, sun_elevation_deg=45), cfg)
    assert pinned.sun_at(0) == pytest.approx(pinned.sun_at(int(3600e9)))
    cam.render(pose, 10_000_000_000)
    gain = cam.exposure.gain
    left = cam.light_eye(pose @ cam.base_from_optical["left"], pose, early)
    assert gain == pytest.approx(cfg_target(cam) / (255 * left.mean()), rel=1e-6)


def cfg_target(cam) -> float:
    return cam.params.exposure.target_grey
