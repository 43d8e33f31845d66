"""Stereo visual odometry: sequences rendered in process by the stereo camera's renderer at known
poses through the default rock field (straight, arc, turn in place), blank frames that must not
move the pose, the rig read from CameraInfo, and the plugin as a real process over real Zenoh."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import Collector, launched, wait_for
from sojourn.core import codec
from sojourn.core.tf import TfBroadcaster, TfListener, to_msg
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.depth_camera.sample import START_HEIGHT_M
from sojourn.plugins.mars_world import DEFAULT_WORLD, build_meshes, height_at, load_world, raycasting_scene
from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer
from sojourn.plugins.stereo_camera.exposure import AutoExposure
from sojourn.plugins.visual_odometry import RigError, StereoOdometry, StereoRig, VoConfig
from sojourn.plugins.visual_odometry.features import detect_corners
from sojourn.schemas import Image, Odometry

HZ = 2.0                        # the figure-eight launch's camera rate
HEADING = math.radians(35.0)    # the figure-eight's first straight, out of the origin: clear of rocks


class Renders(StereoRenderer):
    """The stereo renderer with each pose's pair rendered once: the tests share their sequences.
    Each pose's pixel noise is seeded by the pose, so a pair does not depend on the test order."""

    def __init__(self, scene):
        super().__init__(scene, StereoCamera.Params())
        self.pairs: dict[tuple, dict[str, np.ndarray]] = {}

    def render(self, world_from_base: RigidTransform) -> dict[str, np.ndarray]:
        key = (*np.round(world_from_base.translation, 9), *np.round(world_from_base.rotation, 9))
        if key not in self.pairs:
            self.rng = np.random.default_rng(abs(hash(key)) % 2**32)
            self.exposure = AutoExposure(self.params.exposure)    # each pair exposed as a first frame
            self.pairs[key] = super().render(world_from_base)
        return self.pairs[key]


@pytest.fixture(scope="module")
def world():
    cfg = load_world(DEFAULT_WORLD)
    return cfg, Renders(raycasting_scene(build_meshes(cfg)))


def on_ground(cfg, x: float, y: float, yaw: float) -> RigidTransform:
    return RigidTransform.from_xyz_yaw(x, y, float(height_at(cfg, x, y)) + START_HEIGHT_M, yaw)


def straight(cfg, n: int, step: float = 0.1) -> list[RigidTransform]:
    return [on_ground(cfg, i * step * math.cos(HEADING), i * step * math.sin(HEADING), HEADING) for i in range(n)]


def arc(cfg, n: int, radius: float = 2.0, step: float = 0.1) -> list[RigidTransform]:
    """A left turn of ``radius`` starting at the origin along HEADING, ``step`` metres per frame."""
    cx, cy = -radius * math.sin(HEADING), radius * math.cos(HEADING)
    poses = []
    for i in range(n):
        yaw = HEADING + i * step / radius
        poses.append(on_ground(cfg, cx + radius * math.sin(yaw), cy - radius * math.cos(yaw), yaw))
    return poses


def turn_in_place(cfg, n: int, step_deg: float = 6.0) -> list[RigidTransform]:
    return [on_ground(cfg, 0.0, 0.0, HEADING + math.radians(i * step_deg)) for i in range(n)]


def rig_of(renderer) -> StereoRig:
    infos = renderer.camera_infos(0)
    return StereoRig.from_infos(infos["left"], infos["right"])


def run(renderer, poses, frames: dict[int, np.ndarray] | None = None, config: VoConfig | None = None):
    """The odometry over renders at ``poses`` (``frames`` replaces some left images); the base
    poses it estimated, relative to its start, and the frame results."""
    vo = StereoOdometry(rig_of(renderer), config or VoConfig())
    b = renderer.base_from_optical["left"]
    estimates, results = [], []
    for i, pose in enumerate(poses):
        pair = renderer.render(pose)
        if frames and i in frames:
            pair = {"left": frames[i], "right": frames[i]}
        result = vo.process_frame(pair["left"], pair["right"], i / HZ)
        results.append(result)
        estimates.append(b @ RigidTransform.from_matrix(result.pose) @ b.inverse())
    return estimates, results


def relative(poses: list[RigidTransform]) -> list[RigidTransform]:
    first = poses[0].inverse()
    return [first @ p for p in poses]


def heading_error(a: RigidTransform, b: RigidTransform) -> float:
    return abs(math.remainder(a.yaw - b.yaw, 2 * math.pi))


@pytest.mark.parametrize("path, n, max_error_m, max_yaw_deg", [
    (straight, 10, 0.05, 1.0),          # 0.9 m forward
    (arc, 10, 0.05, 1.5),               # 0.9 m of a 2 m radius, turning 26°
    (turn_in_place, 10, 0.03, 1.5),     # 54° on the spot
])
def test_motion_is_estimated_along_known_paths(world, path, n, max_error_m, max_yaw_deg):
    cfg, renderer = world
    truth = relative(path(cfg, n))
    estimates, results = run(renderer, path(cfg, n))
    assert all(r.accepted for r in results), [r.reason for r in results]
    assert min(r.inliers for r in results[1:]) >= VoConfig().motion.min_inliers
    errors = [np.linalg.norm(e.translation - t.translation) for e, t in zip(estimates, truth)]
    assert max(errors) < max_error_m, errors
    assert math.degrees(heading_error(estimates[-1], truth[-1])) < max_yaw_deg
    # What was driven was seen: the last pose is far from the start where it should be.
    moved = np.linalg.norm(truth[-1].translation)
    assert np.linalg.norm(estimates[-1].translation) == pytest.approx(moved, abs=max_error_m)
    # The covariance is a covariance, and it does not shrink as the rover goes on.
    cov = [r.covariance for r in results]
    assert all(np.all(np.linalg.eigvalsh((c + c.T) / 2) >= -1e-12) for c in cov)
    assert np.trace(cov[-1]) > np.trace(cov[1]) > 0


def navigation_setting() -> VoConfig:
    """The visual odometry's settings in launch/navigate.yaml (the SLAM's distance there)."""
    from sojourn.core.launch import load_launch

    launch = load_launch(Path(__file__).resolve().parents[1] / "launch" / "navigate.yaml")
    return VoConfig.model_validate(next(p for p in launch.spec.plugins if p.plugin == "visual_odometry").params["vo"])


@pytest.mark.parametrize("path, n, max_error_m, max_yaw_deg", [
    (straight, 10, 0.03, 1.0),
    (arc, 10, 0.05, 1.5),
    (turn_in_place, 10, 0.03, 1.5),
])
def test_the_navigations_pair_to_pair_setting_measures_the_same_paths(world, path, n, max_error_m, max_yaw_deg):
    """navigate.yaml measures the pairs against a keyframe only a pair or two old (a keyframe keeps
    fewer than its min_tracked inliers after a pair or two) with 7-px windows: the motion along the
    same known paths is as right, and on the straight within 3 cm over 0.9 m."""
    cfg, renderer = world
    setting = navigation_setting()
    truth = relative(path(cfg, n))
    estimates, results = run(renderer, path(cfg, n), config=setting)
    assert all(r.accepted for r in results), [r.reason for r in results]
    keyframes = sum(r.keyframe for r in results[1:])
    assert keyframes >= (n - 1) // 3, [r.inliers for r in results]
    assert keyframes > sum(r.keyframe for r in run(renderer, path(cfg, n))[1][1:])
    errors = [np.linalg.norm(e.translation - t.translation) for e, t in zip(estimates, truth)]
    assert max(errors) < max_error_m, errors
    assert math.degrees(heading_error(estimates[-1], truth[-1])) < max_yaw_deg


def test_a_renderer_without_a_scene_still_gives_its_rig():
    """The benches read the rig and the camera's mount from a renderer built without a world's scene."""
    renderer = StereoRenderer(None, StereoCamera.Params())
    rig = rig_of(renderer)
    assert rig.baseline_m == pytest.approx(StereoCamera.Params().baseline_m)
    assert renderer.base_from_optical["left"].translation[1] > renderer.base_from_optical["right"].translation[1]


def test_blank_sky_and_lens_cap_frames_do_not_move_the_pose(world):
    cfg, renderer = world
    poses = straight(cfg, 10)
    h, w = renderer.params.height, renderer.params.width
    sky = np.full((h, w), 150, np.uint8)
    cap = np.clip(np.random.default_rng(3).normal(6.0, 1.0, (h, w)), 0, 255).astype(np.uint8)  # dark, noisy
    estimates, results = run(renderer, poses, frames={5: sky, 8: cap})
    truth = relative(poses)
    assert [i for i, r in enumerate(results) if not r.accepted] == [5, 8]
    assert results[5].reason == results[8].reason == "blank image"
    # A blank frame carries the pose on by the last good motion (0.1 m a frame): no jump, and
    # near where the rover was; only the covariance says that the frame was not seen.
    for i in (5, 8):
        step = np.linalg.norm(estimates[i].translation - estimates[i - 1].translation)
        assert step == pytest.approx(0.1, abs=0.02)
        assert np.linalg.norm(estimates[i].translation - truth[i].translation) < 0.05
        assert np.trace(results[i].covariance) > np.trace(results[i - 1].covariance)
    # And the tracking takes up again afterwards, as accurately as without the blanks.
    assert np.linalg.norm(estimates[-1].translation - truth[-1].translation) < 0.04
    assert math.degrees(heading_error(estimates[-1], truth[-1])) < 1.0


def test_a_long_blank_stops_the_coasting(world):
    """The last good velocity is not extrapolated for ever: after coast_frames the pose holds."""
    cfg, renderer = world
    vo = StereoOdometry(rig_of(renderer), VoConfig())
    for i, pose in enumerate(straight(cfg, 3)):
        pair = renderer.render(pose)
        vo.process_frame(pair["left"], pair["right"], i / HZ)
    black = np.zeros((renderer.params.height, renderer.params.width), np.uint8)
    positions = [vo.process_frame(black, black, (3 + i) / HZ).pose[:3, 3] for i in range(15)]
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    coast = VoConfig().motion.coast_frames
    assert np.all(steps[:coast - 1] == pytest.approx(0.1, abs=0.02))   # 0.1 m per frame as before ...
    assert np.all(steps[coast:] == 0)                                   # ... then it stops


def test_corners_are_spread_over_the_grid(world):
    cfg, renderer = world
    image = renderer.render(on_ground(cfg, 0.0, 0.0, HEADING))["left"]
    f = VoConfig().features
    corners = detect_corners(image, f)
    cells = (corners[:, 1] * f.grid_rows // image.shape[0]) * f.grid_cols + corners[:, 0] * f.grid_cols // image.shape[1]
    _, counts = np.unique(cells.astype(int), return_counts=True)
    assert len(corners) > 150 and counts.max() <= f.per_cell and len(counts) >= f.grid_cols * f.grid_rows // 2
    assert np.all((corners >= f.border_px) & (corners <= np.array(image.shape[::-1]) - 1 - f.border_px))
    assert len(detect_corners(np.full_like(image, 90), f)) == 0


def test_the_rig_comes_from_the_camera_infos_and_bad_ones_are_named(world):
    _, renderer = world
    infos = renderer.camera_infos(0)
    rig = StereoRig.from_infos(infos["left"], infos["right"])
    assert rig.baseline_m == pytest.approx(0.064) and (rig.width, rig.height) == (424, 400)
    bad = infos["right"].model_copy(deep=True)
    bad.p[0, 3] = 0.0
    with pytest.raises(RigError, match="right camera_info p\\[0, 3\\]"):
        StereoRig.from_infos(infos["left"], bad)
    distorted = infos["left"].model_copy(deep=True)
    distorted.d[0] = 0.1
    with pytest.raises(RigError, match="distortion"):
        StereoRig.from_infos(distorted, infos["right"])
    with pytest.raises(RigError, match="left and right images must have one size"):
        StereoRig.from_infos(infos["left"], infos["right"].model_copy(update={"width": 100}))


# -- the plugin as a process -------------------------------------------------------------------

LAUNCH = """
sigint_timeout_s: 3
plugins:
  - {name: tf, plugin: tf}
  - name: vo
    plugin: visual_odometry
    params: {publish_tf: true, odom_frame: visual_odom}
"""


def test_plugin_turns_published_stereo_pairs_into_odometry(world, tmp_path, namespace, port):
    cfg, renderer = world
    poses = straight(cfg, 6)
    pairs = [renderer.render(p) for p in poses]
    with launched(tmp_path, namespace, port, LAUNCH, "tf", "vo") as run:
        session = run.session
        odom = Collector(session, f"{namespace}/stereo/odom", Odometry)
        p = renderer.params
        TfBroadcaster(session, namespace, "camera").send(
            [to_msg("base_link", p.left_frame, 0, renderer.base_from_optical["left"])], static=True)
        pubs = {k: session.declare_publisher(f"{namespace}/{k}") for k in
                ("left/image_raw", "right/image_raw", "left/camera_info", "right/camera_info")}
        t0 = time.time_ns()
        # Pairs the odometry cannot use, which it must drop without falling over: depth-like
        # float images, and images of a size that is not the camera_info's.
        for stamp, image, encoding in ((t0 - 2_000_000_000, np.ones((400, 424), np.float32), "32FC1"),
                                       (t0 - 1_000_000_000, np.zeros((40, 42), np.uint8), "mono8")):
            infos = renderer.camera_infos(stamp)
            for side in ("left", "right"):
                pubs[f"{side}/image_raw"].put(codec.encode(Image.from_array(image, encoding, infos[side].header)))
            time.sleep(0.02)
            for side in ("left", "right"):
                pubs[f"{side}/camera_info"].put(codec.encode(infos[side]))
            time.sleep(0.1)
        stamps = [t0 + int(i * 1e9 / HZ) for i in range(len(pairs))]
        for i, (pair, stamp) in enumerate(zip(pairs, stamps)):
            infos = renderer.camera_infos(stamp)
            for side in ("right", "left"):   # either half may come first, and before its camera_info
                pubs[f"{side}/image_raw"].put(codec.encode(Image.from_array(pair[side], "mono8", infos[side].header)))
            time.sleep(0.02)
            for side in ("left", "right"):
                pubs[f"{side}/camera_info"].put(codec.encode(infos[side]))
            if i == 0:
                wait_for(lambda: len(odom) >= 1, timeout=30, what="the first odometry")   # a loaded machine
            time.sleep(0.15)
        wait_for(lambda: len(odom) >= len(pairs), timeout=10, what="odometry of every pair")
        assert [o.header.stamp for o in odom.items] == stamps   # the first pair too, though it came first
        last = odom.items[-1]
        assert last.header.frame_id == "visual_odom" and last.child_frame_id == "base_link"
        truth = poses[0].inverse() @ poses[-1]
        got = last.pose.pose.position
        assert np.linalg.norm([got.x - truth.translation[0], got.y - truth.translation[1]]) < 0.04
        assert got.x == pytest.approx(0.5, abs=0.04)          # 0.5 m straight ahead of base_link
        assert last.twist.twist.linear.x == pytest.approx(0.1 * HZ, abs=0.05)
        assert np.all(np.diag(last.pose.covariance) > 0)
        tf = TfListener(session, namespace)
        on_tf = tf.lookup("visual_odom", "base_link", timeout_s=5)
        assert np.allclose(on_tf.translation, [got.x, got.y, got.z], atol=1e-6)
    assert "Traceback" not in run.out, run.out
    assert "dropping 32FC1 images" in run.out and "the camera_info says 424×400" in run.out, run.out
