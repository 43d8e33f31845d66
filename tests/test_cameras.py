"""The simulated depth camera and stereo pair: pinhole rays cast from the TF pose into the world,
as units (through their renderers) and the depth camera as a real process."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from conftest import Collector, GroundTruth, launched, wait_for
from test_mars_world import TINY, tiny_world
from sojourn.core.tf import TfListener
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.depth_camera import (
    OPTICAL_FROM_LINK, DepthCamera, DepthRenderer, camera_info, cast_pinhole, intrinsics, mount_transform,
)
from sojourn.plugins.depth_camera.sample import colorize_depth, write_png
from sojourn.plugins.mars_world import build_meshes, raycasting_scene
from sojourn.plugins.stereo_camera import OCTAVES, StereoCamera, StereoRenderer, albedo, value_noise
from sojourn.plugins.stereo_camera.exposure import Exposure

#: A noiseless sensor at a fixed gain: images that are a function of the scene alone.
IDEAL = Exposure(auto=False, full_well_e=None, read_noise_dn=0.0)
from sojourn.schemas import CameraInfo, Header, Image, PointCloud

ROCK, ROCK_R = np.array([5.0, 0.0, 0.0]), 1.0  # TINY's rock: a sphere centred on the flat ground


@pytest.fixture(scope="module")
def tiny_scene(tmp_path_factory):
    return raycasting_scene(build_meshes(tiny_world(tmp_path_factory.mktemp("world"))))


def depth_camera(scene, **params) -> DepthRenderer:
    return DepthRenderer(scene, DepthCamera.Params(**params))


def to_world(renderer, base: RigidTransform, points: np.ndarray) -> np.ndarray:
    return (base @ renderer.base_from_optical).apply(points.astype(np.float64))


def on_rock(world_points: np.ndarray, tol: float) -> np.ndarray:
    return np.abs(np.linalg.norm(world_points - ROCK, axis=1) - ROCK_R) < tol


# -- depth camera ----------------------------------------------------------------------------

def test_optical_frame_is_z_forward_x_right_y_down():
    m = OPTICAL_FROM_LINK.as_matrix()[:3, :3]  # columns: the optical axes in the link frame
    assert np.allclose(m[:, 2], [1, 0, 0]) and np.allclose(m[:, 0], [0, -1, 0]) and np.allclose(m[:, 1], [0, 0, -1])
    # Pitched down by tilt_deg: the optical axis points forward and down in base_link.
    axis = (mount_transform((0, 0, 0), 20.0) @ OPTICAL_FROM_LINK).apply([[0, 0, 1]])[0]
    assert np.allclose(axis, [math.cos(math.radians(20)), 0, -math.sin(math.radians(20))])


def test_depth_camera_sees_the_rock_at_its_depth_straight_ahead(tiny_scene):
    cam = depth_camera(tiny_scene, width=161, height=91, tilt_deg=0.0, noise_k=0.0)
    base = RigidTransform.from_xyz_yaw(1.0, 0.0, 0.065, 0.0)
    depth, points = cam.render(base)
    o = (base @ cam.base_from_optical).translation
    want = ROCK[0] - o[0] - math.sqrt(ROCK_R**2 - o[2] ** 2)  # the rock's section at the camera's height
    assert depth[45, 80] == pytest.approx(want, abs=0.01)
    # The centre pixel's point is on the optical axis, z forward.
    centre = points[np.argmin(np.hypot(points[:, 0], points[:, 1]))]
    assert abs(centre[0]) < 1e-6 and abs(centre[1]) < 1e-6 and centre[2] == pytest.approx(want, abs=0.01)
    # Every point, taken back to the world, is on the rock or on the flat ground (z = 0).
    world = to_world(cam, base, points)
    rock, ground = on_rock(world, 0.03), np.abs(world[:, 2]) < 1e-3
    assert np.all(rock | ground) and rock.sum() > 500
    # Image left is world +y (the camera faces +x): the rock is centred, the ground below it.
    assert np.all(points[ground][:, 1] > 0)  # y down: the ground is in the lower half


def test_depth_camera_follows_the_rover_pose_and_yaw(tiny_scene):
    cam = depth_camera(tiny_scene, width=161, height=91, tilt_deg=0.0, noise_k=0.0)
    base = RigidTransform.from_xyz_yaw(1.0, 3.0, 0.065, math.atan2(-3.0, 4.0))  # looking at the rock from aside
    depth, points = cam.render(base)
    world = to_world(cam, base, points)
    assert np.all(on_rock(world, 0.03) | (np.abs(world[:, 2]) < 1e-3))
    o = (base @ cam.base_from_optical).translation
    want = np.linalg.norm(ROCK[:2] - o[:2]) - math.sqrt(ROCK_R**2 - o[2] ** 2)
    assert depth[45, 80] == pytest.approx(want, abs=0.01)


def test_a_tilted_depth_camera_sees_the_ground_at_the_expected_distance(tiny_scene):
    tilt = 20.0
    cam = depth_camera(tiny_scene, width=161, height=91, tilt_deg=tilt, noise_k=0.0)
    base = RigidTransform.from_xyz_yaw(-3.0, 0.0, 0.065, math.pi)  # the rock behind, 17 m of ground ahead
    depth, points = cam.render(base)
    h = (base @ cam.base_from_optical).translation[2]
    # Along the optical axis the ground is h / sin(tilt) away; for any pixel row v the depth is
    # h / (sin(tilt) + cos(tilt) (v - cy) / fy), whatever the column (a plane seen by a pitched pinhole).
    assert depth[45, 80] == pytest.approx(h / math.sin(math.radians(tilt)), rel=1e-4)
    k = cam.k
    v = np.arange(91)
    s, c = math.sin(math.radians(tilt)), math.cos(math.radians(tilt))
    denom = s + c * (v - k[1, 2]) / k[1, 1]
    want = np.where(denom > 0, h / np.where(denom > 0, denom, 1), np.inf)
    seen = np.isfinite(depth)
    assert np.array_equal(seen, np.broadcast_to((want <= 10.0)[:, None], seen.shape))
    assert np.allclose(depth[seen], np.broadcast_to(want[:, None], seen.shape)[seen], rtol=1e-4)
    assert len(points) == seen.sum() and np.allclose(to_world(cam, base, points)[:, 2], 0.0, atol=1e-3)


def test_points_outside_the_range_are_dropped(tiny_scene):
    base = RigidTransform.from_xyz_yaw(1.0, 0.0, 0.065, 0.0)
    full = depth_camera(tiny_scene, width=161, height=91, tilt_deg=0.0, noise_k=0.0)
    near = depth_camera(tiny_scene, width=161, height=91, tilt_deg=0.0, noise_k=0.0, range_max=2.5)
    d_full, p_full = full.render(base)
    d_near, p_near = near.render(base)
    assert p_full[:, 2].max() > 2.5 and p_near[:, 2].max() <= 2.5  # the rock, 2.74 m away and more, is gone
    assert len(p_near) == int((d_full <= 2.5).sum()) and not on_rock(to_world(near, base, p_near), 0.03).any()
    assert np.all(np.isposinf(d_near[d_full > 2.5])) and on_rock(to_world(full, base, p_full), 0.03).sum() > 500
    # Straight down from 0.245 m with a 0.3 m minimum range: nothing at all.
    down = depth_camera(tiny_scene, width=33, height=19, tilt_deg=90.0, noise_k=0.0, range_min=0.3)
    d_down, p_down = down.render(base)
    assert len(p_down) == 0 and np.all(np.isneginf(d_down))  # REP-118: -inf is too near
    # Above the ground, level, with nothing ahead within range: only the ground below the horizon.
    assert np.all(np.isposinf(full.render(RigidTransform.from_xyz_yaw(1.0, 0.0, 0.065, math.pi))[0][:40]))


def test_depth_noise_grows_with_the_square_of_the_distance_and_is_seeded(tiny_scene):
    base = RigidTransform.from_xyz_yaw(1.0, 0.0, 0.065, 0.0)
    truth = depth_camera(tiny_scene, width=161, height=91, tilt_deg=0.0, noise_k=0.0).render(base)[0]
    cam = depth_camera(tiny_scene, width=161, height=91, tilt_deg=0.0, noise_k=0.005, seed=3)
    noisy = cam.render(base)[0]
    ok = np.isfinite(truth) & np.isfinite(noisy)
    err, z = noisy[ok] - truth[ok], truth[ok]
    for lo, hi in ((0.5, 1.0), (2.5, 4.0)):
        band = (z > lo) & (z < hi)
        assert np.std(err[band] / z[band] ** 2) == pytest.approx(0.005, rel=0.15)
    again = depth_camera(tiny_scene, width=161, height=91, tilt_deg=0.0, noise_k=0.005, seed=3).render(base)[0]
    assert np.array_equal(noisy, again, equal_nan=True)
    assert not np.array_equal(noisy, cam.render(base)[0], equal_nan=True)  # fresh noise each frame


def test_camera_info_matches_the_field_of_view_and_the_points_project_onto_their_pixels(tiny_scene):
    p = DepthCamera.Params()
    k = intrinsics(p.width, p.height, p.hfov_deg)
    assert 2 * math.degrees(math.atan((p.width / 2) / k[0, 0])) == pytest.approx(86.0)
    info = camera_info(Header(frame_id="depth_camera_optical_frame"), k, p.width, p.height)
    assert info.width == 640 and info.height == 360 and np.allclose(info.p[:, :3], info.k)
    assert np.all(info.p[:, 3] == 0) and np.all(info.d == 0) and np.allclose(info.r, np.eye(3))
    cam = depth_camera(tiny_scene, width=64, height=36, tilt_deg=10.0, noise_k=0.0)
    depth, points = cam.render(RigidTransform.from_xyz_yaw(1.0, 0.0, 0.065, 0.0))
    uvw = points.astype(np.float64) @ cam.k.T
    uv = uvw[:, :2] / uvw[:, 2:]
    assert np.allclose(uv, np.rint(uv), atol=1e-3)  # each point lies on its pixel's ray
    vv, uu = np.nonzero(np.isfinite(depth))
    assert np.array_equal(np.rint(uv).astype(int), np.column_stack([uu, vv]))  # row-major order
    assert np.allclose(depth[vv, uu], points[:, 2])
    Image.from_array(depth, "32FC1")  # a valid REP-118 depth image


def test_sample_png_writer_and_colour_map(tmp_path):
    import zlib

    img = colorize_depth(np.array([[0.2, np.nan], [5.0, 10.0]], dtype=np.float32), 0.105, 10.0)
    assert img.shape == (2, 2, 3) and np.all(img[0, 1] == 0) and not np.array_equal(img[1, 0], img[1, 1])
    data = write_png(tmp_path / "x.png", img).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    idat = data[data.index(b"IDAT") + 4:data.index(b"IEND") - 8]
    rows = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(2, 1 + 6)
    assert np.array_equal(rows[:, 1:].reshape(2, 2, 3), img)


# -- stereo camera ---------------------------------------------------------------------------

def wall_scene(distance: float):
    """A flat vertical wall, x = distance, facing the origin; 40 × 40 m."""
    import open3d as o3d

    v = np.array([[distance, -20, -20], [distance, 20, -20], [distance, 20, 20], [distance, -20, 20]], np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(np.array([[0, 2, 1], [0, 3, 2]], np.uint32)))
    return scene


def disparity(left: np.ndarray, right: np.ndarray, max_shift: int = 30) -> float:
    """The shift d (pixels, sub-pixel) for which left[:, u] best matches right[:, u - d], by normalized
    cross-correlation over a band of rows around the image centre."""
    h = left.shape[0]
    band_l = left[h // 2 - 20:h // 2 + 20].astype(np.float64)
    band_r = right[h // 2 - 20:h // 2 + 20].astype(np.float64)
    scores = []
    for d in range(max_shift + 1):
        a = band_l[:, max_shift:]
        b = band_r[:, max_shift - d:band_r.shape[1] - d]
        a, b = a - a.mean(), b - b.mean()
        scores.append((a * b).sum() / math.sqrt((a * a).sum() * (b * b).sum()))
    i = int(np.argmax(scores))
    assert 0 < i < max_shift and scores[i] > 0.9, scores
    s0, s1, s2 = scores[i - 1:i + 2]
    return i + 0.5 * (s0 - s2) / (s0 - 2 * s1 + s2)


@pytest.mark.parametrize("distance", [1.0, 2.5])
def test_stereo_pair_of_a_wall_shows_the_disparity_fx_b_over_d(distance):
    params = StereoCamera.Params(mount_xyz=(0.0, 0.0, 0.0), tilt_deg=0.0, exposure=IDEAL)
    cam = StereoRenderer(wall_scene(distance), params)
    images = cam.render(RigidTransform.identity())
    assert images["left"].shape == (400, 424) and images["left"].dtype == np.uint8
    assert images["left"].std() > 10  # textured, not flat
    want = cam.k[0, 0] * params.baseline_m / distance
    assert disparity(images["left"], images["right"]) == pytest.approx(want, abs=0.25)


def test_stereo_texture_is_fixed_to_the_world(tiny_scene):
    # The rover's own shadow moves with it: left out, as it would differ between the two poses.
    params = StereoCamera.Params(exposure=IDEAL, rover_shadow_box=None, tilt_deg=25.0, width=212, height=200)
    cam = StereoRenderer(tiny_scene, params)
    a_pose = RigidTransform.from_xyz_yaw(-2.0, 0.0, 0.065, 0.0)
    b_pose = RigidTransform.from_xyz_yaw(-1.7, 0.2, 0.065, math.radians(10))
    a_cam, b_cam = a_pose @ cam.base_from_optical["left"], b_pose @ cam.base_from_optical["left"]
    image_a = cam.render_eye(a_cam).astype(np.float64)
    image_b = cam.render_eye(b_cam).astype(np.float64)
    # The ground points B sees, projected into A, read (nearly) the same grey there: the flat
    # ground is shaded alike from both poses, so only the texture, fixed to the world, is left.
    hits = cast_pinhole(tiny_scene, b_cam, cam.rays)
    vb, ub = np.nonzero(hits["ids"] == 0)
    world = hits["points"][vb, ub]
    in_a = a_cam.inverse().apply(world)
    uvw = in_a @ cam.k.T
    u, v = uvw[:, 0] / uvw[:, 2], uvw[:, 1] / uvw[:, 2]
    inside = (in_a[:, 2] > 0) & (u > 0) & (u < params.width - 1) & (v > 0) & (v < params.height - 1)
    u, v, vb, ub = u[inside], v[inside], vb[inside], ub[inside]
    assert inside.sum() > 5000
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - u0, v - v0
    read_a = (image_a[v0, u0] * (1 - fu) * (1 - fv) + image_a[v0, u0 + 1] * fu * (1 - fv)
              + image_a[v0 + 1, u0] * (1 - fu) * fv + image_a[v0 + 1, u0 + 1] * fu * fv)
    read_b = image_b[vb, ub]
    assert np.corrcoef(read_a, read_b)[0, 1] > 0.9
    assert np.median(np.abs(read_a - read_b)) < 4
    # And the albedo is a function of the world point alone.
    pts = np.random.default_rng(0).uniform(-10, 10, (1000, 3))
    assert np.array_equal(albedo(pts), albedo(pts.copy())) and 0.15 < albedo(pts).min() < albedo(pts).max() < 0.85


def test_the_pair_rendered_on_two_threads_is_the_pair_rendered_eye_after_eye(tiny_scene):
    params = StereoCamera.Params(tilt_deg=20.0, width=212, height=200, sun_azimuth_deg=120, sun_elevation_deg=25)
    base = RigidTransform.from_xyz_yaw(-2.0, 0.3, 0.065, 0.2)
    pair = StereoRenderer(tiny_scene, params).render(base, 7)
    cam = StereoRenderer(tiny_scene, params)     # the same steps, one eye and then the other
    sun = cam.sun_at(7)
    light = {side: cam.light_eye(base @ t, base, sun) for side, t in cam.base_from_optical.items()}
    gain = cam.exposure.meter(light["left"])
    for side in ("left", "right"):
        assert np.array_equal(pair[side], cam.exposure.image(light[side], gain, cam.rng)), side


def _value_noise_in_numpy(points: np.ndarray, cell: float, seed: int) -> np.ndarray:
    """The texture's value noise written out in whole-array numpy: lattice corners hashed with
    wrapping uint64 arithmetic (a splitmix64-like finaliser), smoothstep weights in float32."""
    primes = (np.uint64(0x9E3779B185EBCA87), np.uint64(0xC2B2AE3D27D4EB4F), np.uint64(0x165667B19E3779F9))
    p = points / cell
    i = np.floor(p)
    f = (p - i).astype(np.float32)
    s = f * f * (3.0 - 2.0 * f)
    i = i.astype(np.int64).astype(np.uint64)
    salt = np.uint64((seed * 0x27D4EB2F165667C5 + 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF)
    corner = [(i[:, a] * primes[a], (i[:, a] + np.uint64(1)) * primes[a]) for a in range(3)]
    weight = [(1.0 - s[:, a], s[:, a]) for a in range(3)]
    out = np.zeros(len(p), dtype=np.float32)
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                h = corner[0][dx] ^ corner[1][dy] ^ salt ^ corner[2][dz]
                h ^= h >> np.uint64(31)
                h *= np.uint64(0xBF58476D1CE4E5B9)
                h ^= h >> np.uint64(29)
                mix = (h >> np.uint64(40)).astype(np.float32) * np.float32(1.0 / (1 << 24))
                out += weight[0][dx] * weight[1][dy] * weight[2][dz] * mix
    return out


def test_the_compiled_texture_is_the_numpy_formula_to_the_bit():
    rng = np.random.default_rng(4)
    pts = np.concatenate([rng.uniform(-40, 40, (20000, 3)), rng.normal(0, 1e-3, (500, 3)), [[1e5, -1e5, 3.0]]])
    for n, (cell, _) in enumerate(OCTAVES):
        assert np.array_equal(value_noise(pts, cell, n), _value_noise_in_numpy(pts, cell, n)), cell
    total = sum(w for _, w in OCTAVES)
    v = sum(w * _value_noise_in_numpy(pts, cell, n) for n, (cell, w) in enumerate(OCTAVES)) / total
    assert np.array_equal(albedo(pts), np.clip(0.5 + 2.2 * (v - 0.5), 0.0, 1.0) * 0.6 + 0.2)


def test_stereo_camera_infos_and_sun_shading(tiny_scene):
    params = StereoCamera.Params()
    cam = StereoRenderer(tiny_scene, params)
    infos = cam.camera_infos(123)
    left, right = infos["left"], infos["right"]
    assert left.header.frame_id == "stereo_left_optical_frame" and right.header.frame_id == "stereo_right_optical_frame"
    assert left.header.stamp == right.header.stamp == 123
    assert np.array_equal(left.k, right.k) and left.p[0, 3] == 0
    assert right.p[0, 3] == pytest.approx(-left.k[0, 0] * 0.064)
    assert 2 * math.degrees(math.atan((424 / 2) / left.k[0, 0])) == pytest.approx(100.0)
    # The eyes are 64 mm apart along base_link's y, the left one on the left (+y).
    l_o, r_o = cam.base_from_optical["left"].translation, cam.base_from_optical["right"].translation
    assert np.allclose(l_o - r_o, [0, 0.064, 0])
    # The rock's sunlit side is brighter than its shadowed side (the sun in the north here).
    sunny = StereoRenderer(tiny_scene, StereoCamera.Params(sun_azimuth_deg=0, sun_elevation_deg=40, exposure=IDEAL,
                                                          tilt_deg=0))
    image = sunny.render(RigidTransform.from_xyz_yaw(1.0, 0.0, 0.065, 0.0))["left"].astype(float)
    hits = cast_pinhole(tiny_scene, RigidTransform.from_xyz_yaw(1.0, 0.0, 0.065, 0.0) @ sunny.base_from_optical["left"],
                        sunny.rays)
    rock = hits["ids"] == 1
    north = rock & (hits["points"][..., 1] > 0.4)
    south = rock & (hits["points"][..., 1] < -0.4)
    assert image[north].mean() > image[south].mean() + 20
    sky = image[hits["ids"] < 0]
    assert sky.size and np.all(sky == sky[0])                       # the sky is flat
    e = math.radians(40)
    light = sunny.light
    want = 255 * light.sky_brightness * (math.sin(e) * (1 + light.sky_share / (1 - light.sky_share)))
    assert sky[0] == pytest.approx(want, abs=0.6)


# -- the depth camera as a process -----------------------------------------------------------

LAUNCH = """
sigint_timeout_s: 3
plugins:
  - {{name: tf, plugin: tf}}
  - name: depth_camera
    plugin: sojourn.plugins.depth_camera:DepthCamera
    params: {{world: {world}, rate_hz: 5, width: 161, height: 91, tilt_deg: 0, seed: 4}}
"""


def test_depth_camera_process_sees_the_rock_from_the_ground_truth_pose(tmp_path, namespace, port):
    world = tmp_path / "tiny.yaml"
    world.write_text(TINY)
    with launched(tmp_path, namespace, port, LAUNCH.format(world=world), "tf", "depth_camera") as run:
        session = run.session
        clouds = Collector(session, f"{namespace}/points", PointCloud)
        depths = Collector(session, f"{namespace}/depth", Image)
        infos = Collector(session, f"{namespace}/camera_info", CameraInfo)
        tf = TfListener(session, namespace)
        p = DepthCamera.Params(tilt_deg=0)
        mount = tf.lookup("base_link", "depth_camera_link", timeout_s=5)  # latched static transforms
        optical = tf.lookup("depth_camera_link", "depth_camera_optical_frame", timeout_s=5)
        assert mount.almost_equal(mount_transform(p.mount_xyz, 0.0)) and optical.almost_equal(OPTICAL_FROM_LINK)
        time.sleep(0.4)
        assert len(clouds) == 0  # no pose yet: no frame

        base = RigidTransform.from_xyz_yaw(1.0, 0.0, 0.065, 0.0)
        run.defer(GroundTruth(session, namespace, base).stop)  # the simulator's ground truth, at 50 Hz
        wait_for(lambda: len(clouds) >= 2 and len(depths) >= 1 and len(infos) >= 1, timeout=10, what="two frames")
        cloud, image, info = clouds.items[-1], depths.items[-1], infos.items[-1]
        assert cloud.header.frame_id == image.header.frame_id == info.header.frame_id == "depth_camera_optical_frame"
        assert cloud.points.dtype == np.float32 and cloud.points.shape[1] == 3
        assert image.encoding == "32FC1" and (image.width, image.height) == (161, 91)
        assert np.allclose(info.k, intrinsics(161, 91, 86.0))
        assert len(cloud.points) > 3000 and np.all(cloud.points[:, 2] <= 10.0)
        # The centre ray meets the rock; the rest is rock or flat ground, within the noise.
        o = (base @ mount @ optical).translation
        want = ROCK[0] - o[0] - math.sqrt(ROCK_R**2 - o[2] ** 2)
        assert image.data[45, 80] == pytest.approx(want, abs=4 * 0.0025 * want**2 + 0.01)
        world_pts = (base @ mount @ optical).apply(cloud.points.astype(np.float64))
        assert np.mean(on_rock(world_pts, 0.15) | (np.abs(world_pts[:, 2]) < 0.05)) > 0.99
    assert run.out.count("skipping frames") == 1, run.out  # logged once while there was no pose


STEREO_LAUNCH = """
sigint_timeout_s: 3
plugins:
  - {{name: tf, plugin: tf}}
  - name: stereo_camera
    plugin: sojourn.plugins.stereo_camera:StereoCamera
    params: {{world: {world}, rate_hz: 4, width: 106, height: 100}}
"""


def test_stereo_camera_process_publishes_the_pair_with_its_calibration(tmp_path, namespace, port):
    world = tmp_path / "tiny.yaml"
    world.write_text(TINY)
    with launched(tmp_path, namespace, port, STEREO_LAUNCH.format(world=world), "tf", "stereo_camera") as run:
        session = run.session
        got = {f"{side}/{kind}": Collector(session, f"{namespace}/{side}/{kind}", cls)
               for side in ("left", "right") for kind, cls in (("image_raw", Image), ("camera_info", CameraInfo))}
        tf = TfListener(session, namespace)
        left = tf.lookup("base_link", "stereo_left_optical_frame", timeout_s=5)
        right = tf.lookup("base_link", "stereo_right_optical_frame", timeout_s=5)
        assert np.allclose(left.translation - right.translation, [0, 0.064, 0])
        base = RigidTransform.from_xyz_yaw(1.0, 0.0, 0.065, 0.0)
        run.defer(GroundTruth(session, namespace, base).stop)  # the simulator's ground truth, at 50 Hz
        wait_for(lambda: all(len(c) >= 1 for c in got.values()), timeout=10, what="a stereo pair")
        l_img, r_img = got["left/image_raw"].items[-1], got["right/image_raw"].items[-1]
        assert l_img.encoding == r_img.encoding == "mono8" and l_img.data.shape == (100, 106)
        assert l_img.header.frame_id == "stereo_left_optical_frame"
        assert r_img.header.frame_id == "stereo_right_optical_frame"
        r_info = got["right/camera_info"].items[-1]
        assert r_info.p[0, 3] == pytest.approx(-r_info.k[0, 0] * 0.064)
        assert l_img.data.std() > 5 and not np.array_equal(l_img.data, r_img.data)
