"""pointcloud_to_scan: synthetic clouds with a known ground plane and known obstacles go through the
stages (ground removal, ROI, down-sampling, projection), and a cloud published with its static
transforms goes through the plugin process to a LaserScan."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pydantic import ValidationError

from conftest import Collector, launched, wait_for
from sojourn.core import codec
from sojourn.core.tf import TfBroadcaster, to_msg
from sojourn.core.transforms import RigidTransform, quat_from_rpy
from sojourn.plugins.depth_camera import OPTICAL_FROM_LINK, mount_transform
from sojourn.plugins.pointcloud_to_scan import PointCloudToScan, finite, thesis_stages, transform
from sojourn.plugins.pointcloud_to_scan.downsample import grid_average, random_sample
from sojourn.plugins.pointcloud_to_scan.ground import GroundConfig, fit_ground, remove_ground
from sojourn.plugins.pointcloud_to_scan.projection import ScanConfig, project
from sojourn.plugins.pointcloud_to_scan.roi import RoiConfig, crop
from sojourn.schemas import Header, LaserScan, PointCloud

GROUND_Z = -0.065          # base_link is at the wheel centres, a wheel radius above the ground
P = PointCloudToScan.Params()


def ground_patch(rng, tilt: RigidTransform = RigidTransform.identity(), n: int = 40_000, sigma: float = 0.01):
    """Noisy ground points 0.5–10 m ahead, ±5 m to the sides, in base_link (tilted by ``tilt``
    about the point under base_link)."""
    xyz = np.column_stack([rng.uniform(0.5, 10, n), rng.uniform(-5, 5, n), rng.normal(0.0, sigma, n)])
    return on_ground(xyz, tilt)


def on_ground(xyz: np.ndarray, tilt: RigidTransform) -> np.ndarray:
    """Points given relative to the ground under base_link, in base_link."""
    return (tilt.apply(xyz) + [0.0, 0.0, GROUND_Z]).astype(np.float32)


def wall(rng, distance: float, bearing_deg: float, width: float = 0.4, height: float = 0.4, n: int = 3000):
    """The camera-facing side of a box standing on the ground: a vertical face perpendicular to
    the bearing, ``distance`` ahead along it. Returned relative to the ground (z up from it)."""
    b = math.radians(bearing_deg)
    along = rng.uniform(-width / 2, width / 2, n)
    centre = distance * np.array([math.cos(b), math.sin(b)])
    side = np.array([-math.sin(b), math.cos(b)])
    xy = centre + along[:, None] * side
    return np.column_stack([xy, rng.uniform(0.0, height, n)])


def stages(points: np.ndarray, params=P, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The plugin's stages in its order (as PointCloudToScan.on_points): (ranges, cloud before projection)."""
    ground_rng, sample_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1)
    points, _ = remove_ground(finite(points), params.ground, ground_rng)
    points = crop(points, params.roi)
    points = grid_average(random_sample(points, params.downsample.random_fraction, sample_rng),
                          params.downsample.grid_cell_m)
    return project(points, params.scan), points


def beam(cfg: ScanConfig, bearing_deg: float) -> int:
    return round((bearing_deg - cfg.angle_min_deg) / cfg.angle_increment_deg)


OBSTACLES = [(4.0, 14.0), (7.0, -25.0)]   # (distance m, bearing °) of the faces' centres


def scene(rng, tilt=RigidTransform.identity()):
    obstacles = on_ground(np.vstack([wall(rng, d, b) for d, b in OBSTACLES]), tilt)
    return np.vstack([ground_patch(rng, tilt), obstacles]), len(obstacles)


def test_ground_plane_is_found_and_removed_leaving_the_obstacles():
    rng = np.random.default_rng(1)
    cloud, n_obstacle = scene(rng)
    plane = fit_ground(cloud, P.ground, np.random.default_rng(0))
    assert plane is not None and plane.tilt_deg() < 0.5
    assert -plane.offset == pytest.approx(GROUND_Z, abs=0.005)   # n ≈ up: height of the plane
    kept, _ = remove_ground(cloud, P.ground, np.random.default_rng(0))
    ground_left = np.abs(kept[:, 2] - GROUND_Z) < P.ground.max_distance_m
    assert ground_left.sum() < 0.001 * (len(cloud) - n_obstacle)     # 5σ of 1 cm noise: none of the ground
    # The obstacles stay, but for their bottom max_distance_m.
    assert (kept[:, 2] > GROUND_Z + P.ground.max_distance_m).sum() == pytest.approx(
        n_obstacle * (1 - P.ground.max_distance_m / 0.4), rel=0.05)


def test_obstacles_are_in_the_scan_at_their_range_and_bearing_and_nothing_else_is():
    rng = np.random.default_rng(2)
    cloud, _ = scene(rng)
    ranges, reduced = stages(cloud)
    cfg = P.scan
    assert len(ranges) == 361 and 20 < len(reduced) < 1000
    hit = np.flatnonzero(np.isfinite(ranges))
    for distance, bearing in OBSTACLES:
        half_width_deg = math.degrees(math.atan2(0.2, distance))
        near = np.abs(hit - beam(cfg, bearing)) <= half_width_deg / cfg.angle_increment_deg + 1
        assert near.sum() >= 0.6 * 2 * half_width_deg / cfg.angle_increment_deg, "the face fills its bearings"
        # A face perpendicular to the bearing: range = distance / cos(offset from its centre);
        # grid means sit within half a cell behind the face.
        offsets = np.radians(cfg.angle_min_deg + hit[near] * cfg.angle_increment_deg - bearing)
        assert ranges[hit[near]] == pytest.approx(distance / np.cos(offsets), abs=0.04)
    on_some_obstacle = np.zeros(len(hit), dtype=bool)
    for distance, bearing in OBSTACLES:
        on_some_obstacle |= np.abs(hit - beam(cfg, bearing)) <= math.degrees(math.atan2(0.2, distance)) / 0.25 + 1
    assert on_some_obstacle.all(), "no beam reads the ground"


def test_tilted_rover_still_removes_the_ground_which_the_roi_alone_would_keep():
    # The terrain ahead rises 6° against the rover (at the foot of a slope) and falls 3° to the right.
    # Nearer obstacles than on the level: the ROI is a box in base_link, and one 7 m up the slope
    # stands above its 0.5 m (see docs/plugins.md).
    tilt = RigidTransform(np.zeros(3), quat_from_rpy(math.radians(3), math.radians(-6), 0.0))
    obstacles = [(2.5, 14.0), (4.0, -25.0)]
    rng = np.random.default_rng(3)
    faces = on_ground(np.vstack([wall(rng, d, b) for d, b in obstacles]), tilt)
    cloud = np.vstack([ground_patch(rng, tilt), faces])
    plane = fit_ground(cloud, P.ground, np.random.default_rng(0))
    assert plane is not None and plane.tilt_deg() == pytest.approx(math.degrees(math.acos(
        math.cos(math.radians(6)) * math.cos(math.radians(3)))), abs=0.5)
    ranges, _ = stages(cloud)
    hit = np.flatnonzero(np.isfinite(ranges))
    assert all(np.sum(np.abs(hit - beam(P.scan, b)) <= 20) >= 10 for _, b in obstacles)
    # Beams hit only near the two obstacles (the tilt moves them a little in x–y).
    assert all(min(abs(i - beam(P.scan, b)) for _, b in obstacles) <= 24 for i in hit)
    # Without the plane fit the rising ground enters the ROI's 0.05–0.5 m band and fills the scan.
    no_ground = P.model_copy(update={"ground": GroundConfig(enabled=False)})
    assert np.isfinite(stages(cloud, no_ground)[0]).sum() > 3 * len(hit)


def test_a_plane_steeper_than_the_angle_bound_is_not_ground():
    tilt = RigidTransform(np.zeros(3), quat_from_rpy(0.0, math.radians(-30), 0.0))
    cloud = ground_patch(np.random.default_rng(4), tilt, n=5000)
    assert fit_ground(cloud, P.ground, np.random.default_rng(0)) is None
    steep = GroundConfig(max_angle_deg=35)
    assert fit_ground(cloud, steep, np.random.default_rng(0)).tilt_deg() == pytest.approx(30, abs=0.5)


def test_a_large_rock_face_is_not_taken_for_the_ground():
    rng = np.random.default_rng(5)
    face = on_ground(wall(rng, 3.0, 0.0, width=4.0, height=2.0, n=15_000), RigidTransform.identity())
    cloud = np.vstack([ground_patch(rng, n=10_000), face])   # more face than ground
    plane = fit_ground(cloud, P.ground, np.random.default_rng(0))
    assert plane is not None and plane.tilt_deg() < 1 and -plane.offset == pytest.approx(GROUND_Z, abs=0.01)


def test_empty_and_all_nan_clouds_give_an_empty_scan():
    for cloud in (np.zeros((0, 3), np.float32), np.full((1000, 3), np.nan, np.float32),
                  np.array([[np.inf, 0, 1], [np.nan, 1, 1]], np.float32)):
        ranges, reduced = stages(cloud)
        assert len(reduced) == 0 and len(ranges) == P.scan.beams and np.all(np.isposinf(ranges))


def test_degenerate_clouds_give_a_scan_not_an_exception():
    one_point = np.tile(np.float32([[3.0, 0.0, 0.2]]), (500, 1))
    line = np.column_stack([np.linspace(1, 5, 500), np.zeros(500), np.full(500, 0.2)]).astype(np.float32)
    for cloud in (one_point, line, one_point[:2]):
        assert fit_ground(cloud, P.ground, np.random.default_rng(0)) is None   # no plane through a line
        ranges, _ = stages(cloud)
        # One beam (bearing 0) reads a point of the cloud's: the nearest of the random 5 %, averaged.
        assert np.isfinite(ranges).sum() == 1 and cloud[:, 0].min() <= ranges[beam(P.scan, 0.0)] <= cloud[:, 0].max()


def test_nan_points_are_dropped_and_the_rest_kept():
    rng = np.random.default_rng(6)
    cloud, _ = scene(rng)
    clean, _ = stages(cloud)
    spoilt = np.vstack([cloud, cloud[:5000]])
    spoilt[len(cloud) + np.arange(5000), rng.integers(0, 3, 5000)] = rng.choice([np.nan, np.inf, -np.inf], 5000)
    ranges, _ = stages(spoilt)
    assert np.isfinite(clean).sum() > 20 and np.array_equal(ranges, clean)   # same seeds, same points left


def test_roi_keeps_the_box_bounds_included():
    pts = np.array([[0, 0, 0.05], [20, -20, 0.5], [-0.01, 0, 0.2], [5, 0, 0.51], [5, 20.1, 0.2], [5, 1, 0.04]],
                   np.float32)
    assert crop(pts, RoiConfig()).tolist() == pts[:2].tolist()
    with pytest.raises(ValidationError, match="roi.z"):
        RoiConfig(z=(0.5, 0.05))


def test_random_sample_keeps_the_fraction_and_grid_average_one_mean_per_cell():
    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 1, (10_000, 3)).astype(np.float32)
    assert len(random_sample(pts, 0.05, rng)) == 500
    kept = random_sample(pts, 0.05, np.random.default_rng(0))
    assert np.array_equal(kept, random_sample(pts, 0.05, np.random.default_rng(0)))   # seeded
    assert len(random_sample(pts[:3], 0.05, rng)) == 1
    # Two clusters in two 5 cm cells: their means.
    a, b = np.array([0.01, 0.01, 0.01]), np.array([0.11, 0.02, 0.03])
    cluster = np.vstack([a + rng.uniform(0, 0.03, (50, 3)), b + rng.uniform(0, 0.01, (20, 3))]).astype(np.float32)
    means = grid_average(cluster, 0.05)
    assert len(means) == 2
    # The cells' means in the order of their (x, y, z) rows, whether numbered by one key or, for a
    # cloud too vast for that (1 µm cells over 2 km), compared row by row.
    def by_rows(points, cell):
        _, inverse = np.unique(np.floor(points / cell), axis=0, return_inverse=True)
        inverse = inverse.ravel()
        return np.array([points[inverse == k].mean(0) for k in range(inverse.max() + 1)])

    spread = rng.uniform(-3, 3, (2000, 3))
    assert np.allclose(grid_average(spread, 0.5), by_rows(spread, 0.5), atol=1e-12)
    far = np.vstack([spread[:50], [[2000.0, 2000.0, 2000.0]]])
    assert np.allclose(grid_average(far, 1e-6), by_rows(far, 1e-6), atol=1e-9)
    assert np.allclose(sorted(means.tolist()), sorted([cluster[:50].mean(0).tolist(), cluster[50:].mean(0).tolist()]),
                       atol=1e-6)


def test_projection_takes_the_nearest_point_per_bearing_and_leaves_out_of_range_points():
    cfg = ScanConfig(angle_min_deg=-10, angle_max_deg=10, angle_increment_deg=1, range_min=0.5, range_max=5,
                     reduce="nearest")
    pts = np.array([[2, 0, 0.1], [3, 0, 0.3], [0.3, 0, 0.1],                       # nearest of beam 10 is 2 m
                    [4 * math.cos(math.radians(5)), 4 * math.sin(math.radians(5)), 0.2],   # beam 15
                    [6, 0.1, 0.2], [1, 1, 0.2]], np.float32)                        # too far; outside the fov
    r = project(pts, cfg)
    assert len(r) == 21 and r[10] == pytest.approx(2) and r[15] == pytest.approx(4, abs=1e-5)
    assert np.isfinite(r).sum() == 2


def test_projection_can_read_a_percentile_of_each_beams_points():
    nearest = ScanConfig(angle_min_deg=-10, angle_max_deg=10, angle_increment_deg=1, range_min=0.5, range_max=5,
                         reduce="nearest")
    assert project(np.array([[x, 0, 0.2] for x in (1.4, 1.0, 1.2, 1.3, 1.1)], np.float32),
                   nearest.model_copy(update={"reduce": "percentile", "percentile": 50.0}))[10] == pytest.approx(1.2)
    lower = nearest.model_copy(update={"reduce": "percentile", "percentile": 25.0})
    ahead = np.array([[x, 0, 0.2] for x in (1.4, 1.0, 1.2, 1.3, 1.1)], np.float32)   # five points on beam 10
    side = np.array([[3 * math.cos(math.radians(5)), 3 * math.sin(math.radians(5)), 0.2]], np.float32)  # one, beam 15
    pts = np.vstack([ahead, side, [[0.2, 0, 0.1], [9, 0, 0.1]]]).astype(np.float32)  # out of range: left out
    assert project(pts, nearest)[10] == pytest.approx(1.0)
    r = project(pts, lower)
    assert r[10] == pytest.approx(1.1) and r[15] == pytest.approx(3, abs=1e-5) and np.isfinite(r).sum() == 2
    assert project(pts, lower.model_copy(update={"percentile": 100.0}))[10] == pytest.approx(1.4)
    assert np.all(np.isposinf(project(pts[:0], lower)))
    with pytest.raises(ValidationError):
        ScanConfig(reduce="mean")


def test_the_default_stages_read_a_far_noisy_face_where_it_is_and_the_thesiss_read_it_nearer():
    """A face 8 m ahead seen with a D435's depth noise (σ = 0.0025 z², 16 cm there): every point
    through the grid and the median per beam (the defaults) put it where it is; the thesis's random
    5 % and nearest point put it ~40 cm nearer, and nearer still the more points there are — the
    bias that made a rock seem to recede as the rover approached it."""
    rng = np.random.default_rng(3)
    face = wall(rng, 8.0, 0.0, width=1.0, n=60_000)
    sigma = 0.0025 * 8.0 ** 2
    face[:, 0] += rng.normal(0.0, sigma, len(face))       # along the camera's rays, nearly x here
    cloud = on_ground(face, RigidTransform.identity())
    assert P.downsample.random_fraction == 1.0 and P.scan.reduce == "percentile" and P.scan.percentile == 50
    ranges, _ = stages(cloud)
    on_face = np.isfinite(ranges)
    assert on_face.sum() >= 20
    assert np.median(ranges[on_face]) == pytest.approx(8.0, abs=0.03)
    thesis = thesis_stages(P)
    thesis_ranges, _ = stages(cloud, thesis)
    assert np.median(thesis_ranges[np.isfinite(thesis_ranges)]) < 8.0 - 1.5 * sigma
    every_nearest = thesis.model_copy(update={"downsample": P.downsample})
    nearer_still, _ = stages(cloud, every_nearest)
    assert np.median(nearer_still[np.isfinite(nearer_still)]) < np.median(thesis_ranges[np.isfinite(thesis_ranges)])


def test_transform_to_base_link_matches_the_rigid_transform():
    mount = mount_transform((0.26, 0.0, 0.18), 10.0) @ OPTICAL_FROM_LINK
    pts = np.random.default_rng(8).uniform(-5, 5, (100, 3)).astype(np.float32)
    assert np.allclose(transform(pts, mount), mount.apply(pts), atol=1e-5)


# -- the plugin over the bus -------------------------------------------------------------------

LAUNCH = """
sigint_timeout_s: 3
plugins:
  - name: rgbd
    plugin: pointcloud_to_scan
    params: {publish_cloud: true, tf_timeout_s: 0.5}
"""


def test_plugin_turns_a_cloud_with_static_tf_into_a_laserscan(tmp_path, namespace, port):
    # The depth camera's mount and optical frame, as it broadcasts them (statics).
    link = mount_transform((0.26, 0.0, 0.18), 10.0)
    base_from_optical = link @ OPTICAL_FROM_LINK
    cloud, _ = scene(np.random.default_rng(9))
    in_optical = transform(cloud, base_from_optical.inverse())
    with launched(tmp_path, namespace, port, LAUNCH, "rgbd") as run:
        session = run.session
        scans = Collector(session, f"{namespace}/rgbd_scan", LaserScan)
        obstacles = Collector(session, f"{namespace}/obstacles", PointCloud)
        tf = TfBroadcaster(session, namespace, "camera")
        tf.send([to_msg("base_link", "depth_camera_link", 0, link),
                 to_msg("depth_camera_link", "depth_camera_optical_frame", 0, OPTICAL_FROM_LINK)], static=True)
        points = session.declare_publisher(f"{namespace}/points")

        def send(stamp: int, pts: np.ndarray, frame: str = "depth_camera_optical_frame") -> None:
            points.put(codec.encode(PointCloud(header=Header(stamp=stamp, frame_id=frame), points=pts)))

        stamp = time.time_ns()
        deadline = time.monotonic() + 15
        while not len(scans) and time.monotonic() < deadline:   # resent: on a loaded machine the
            send(stamp, in_optical)                              # statics may trail the first cloud
            time.sleep(1.0)
        wait_for(lambda: len(scans), timeout=1, what="a scan of the first cloud")
        scan = scans.items[0]
        assert scan.header.stamp == stamp and scan.header.frame_id == "base_link"
        assert len(scan.ranges) == P.scan.beams and scan.angle_min == pytest.approx(math.radians(-45))
        for distance, bearing in OBSTACLES:
            window = scan.ranges[beam(P.scan, bearing) - 3: beam(P.scan, bearing) + 4]
            assert np.nanmin(window) == pytest.approx(distance, abs=0.05)
        wait_for(lambda: len(obstacles), timeout=5, what="the down-sampled cloud")
        assert obstacles.items[0].header.frame_id == "base_link" and 20 < len(obstacles.items[0].points) < 1000

        # A cloud in a frame TF does not know is dropped (logged); ground-only and all-NaN clouds give
        # empty scans; the node lives on.
        time.sleep(0.3)   # queue=1: each cloud its own handler call
        send(stamp + 1, in_optical, frame="nowhere")
        time.sleep(0.5)
        stamps = lambda: [s.header.stamp for s in scans.items]   # noqa: E731
        send(stamp + 2, transform(ground_patch(np.random.default_rng(10), n=5000), base_from_optical.inverse()))
        wait_for(lambda: stamp + 2 in stamps(), timeout=5, what="the ground-only cloud's scan")
        time.sleep(0.3)
        send(stamp + 3, np.full((500, 3), np.nan, np.float32))
        wait_for(lambda: stamp + 3 in stamps(), timeout=5, what="the all-NaN cloud's scan")
        time.sleep(0.3)
        send(stamp + 4, np.zeros((0, 3), np.float32))             # a frame that saw nothing at all
        wait_for(lambda: stamp + 4 in stamps(), timeout=5, what="the empty cloud's scan")
        assert sorted(set(stamps())) == [stamp, stamp + 2, stamp + 3, stamp + 4]
        assert all(np.all(np.isposinf(s.ranges)) for s in scans.items if s.header.stamp > stamp)
    assert run.proc.returncode == 0, run.out
    assert "no transform base_link ← 'nowhere'" in run.out, run.out


def test_replay_launch_file_runs_a_recording_through_the_plugin(tmp_path):
    """launch/replay_rgbd_scan.yaml on a small recording: three clouds and the camera's statics."""
    from conftest import ROOT, sojourn
    from sojourn.core import bus
    from sojourn.core.recording import McapRecorder, read_messages
    from sojourn.schemas import Clock, TFMessage

    link = mount_transform((0.26, 0.0, 0.18), 10.0)
    in_optical = transform(scene(np.random.default_rng(11))[0], (link @ OPTICAL_FROM_LINK).inverse())
    source, out = tmp_path / "drive.mcap", tmp_path / "scans.mcap"
    second = 1_000_000_000
    with McapRecorder(source) as rec:
        rec.write("rover/tf_static", TFMessage(transforms=[
            to_msg("base_link", "depth_camera_link", second, link),
            to_msg("depth_camera_link", "depth_camera_optical_frame", second, OPTICAL_FROM_LINK)]), second)
        for t in range(2, 5):
            rec.write("rover/clock", Clock(clock=t * second), t * second)
            rec.write("rover/points", PointCloud(header=Header(stamp=t * second, frame_id="depth_camera_optical_frame"),
                                                 points=in_optical), t * second)
    # At the recorded pace (rate 1: a cloud a second), so that a loaded machine's slower first cloud
    # does not make the plugin's one-deep input drop the next (the launch file's rate 5 is for speed).
    run = sojourn("launch", str(ROOT / "launch" / "replay_rgbd_scan.yaml"), "--arg", f"in={source}",
                  "--arg", f"out={out}", "--arg", f"port={bus.free_port()}", "--arg", "rate=1", timeout=60)
    assert run.returncode == 0, run.stdout
    scans = [m for k, _, _, m in read_messages(out) if k == "rover/rgbd_scan"]
    assert [s.header.stamp for s in scans] == [2 * second, 3 * second, 4 * second], run.stdout
    for s in scans:
        distance, bearing = OBSTACLES[0]
        assert np.nanmin(s.ranges[beam(P.scan, bearing) - 3: beam(P.scan, bearing) + 4]) == pytest.approx(distance, abs=0.05)


def test_compare_fit_finds_where_rgbd_scans_sit_against_the_lidar(tmp_path):
    """A recording whose 'RGB-D' scans are cast from 0.1 m ahead of the pose they are stamped
    with: against the LiDAR's map they fit 0.1 m forward, against each other (all shifted alike)
    they agree."""
    from planar_world import World, compose, loop_path
    from test_experiments import NARROW, NS, WIDE, odometry_msg, scan_msg

    from sojourn.core.recording import McapRecorder
    from sojourn.plugins.pointcloud_to_scan.compare import fit
    from sojourn.schemas import TFMessage

    path, world, rng = tmp_path / "offset.mcap", World(2), np.random.default_rng(2)
    with McapRecorder(path) as rec:
        rec.write("r/tf_static", TFMessage(transforms=[to_msg("base_link", "laser", 0, RigidTransform.identity())]), 0)
        for i, t in enumerate(loop_path(520)[:200]):
            stamp = (i + 1) * NS
            rec.write("r/ground_truth", odometry_msg(stamp, "world", t), stamp)
            rec.write("r/odom", odometry_msg(stamp, "odom", t), stamp)
            wide = world.cast(t[:2], WIDE + t[2], 8.0) + rng.normal(0, 0.01, len(WIDE))
            rec.write("r/scan", scan_msg(stamp, "laser", WIDE, wide, 8.0), stamp)
            ahead = compose(t, np.array([0.1, 0.0, 0.0]))
            narrow = world.cast(ahead[:2], NARROW + t[2], 6.0) + rng.normal(0, 0.01, len(NARROW))
            rec.write("r/rgbd_scan", scan_msg(stamp, "base_link", NARROW, narrow, 6.0), stamp)
    offsets = fit(str(path), "r", every=10)
    lidar, previous = (np.median(offsets[k], axis=0) for k in ("lidar_map", "previous_rgbd"))
    assert len(offsets["lidar_map"]) == 20
    assert lidar[0] == pytest.approx(0.1, abs=0.03) and abs(lidar[1]) < 0.03 and abs(lidar[2]) < math.radians(1)
    assert np.all(np.abs(previous[:2]) <= 0.05 + 1e-9) and abs(previous[2]) < math.radians(1)   # a cell at most
