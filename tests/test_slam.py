"""The 2D SLAM: loop closure in a ring corridor, matching against a wrong prior, bad input, map
and trajectory files, CARMEN logs, and the plugin live over the bus."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import yaml

from conftest import Collector, launched, sojourn, wait_for
from planar_world import (BEAMS, World, between, compose, drifting_odometry, loop_path, office_loop, office_slam,
                          pillar_field, scan_at)
from sojourn.core.tf import TfListener
from sojourn.plugins.slam.grid import GridConfig, ProbabilityGrid
from sojourn.plugins.slam.mapfile import MapError, read_map, write_map
from sojourn.plugins.slam.scan import Scan
from sojourn.plugins.slam.slam import Slam2D, SlamConfig
from sojourn.schemas import Odometry, OccupancyGrid, Path, TFMessage

MOUNT = np.array([0.2, 0.0, 0.0])
STEP_NS = 100_000_000


def drive(config: SlamConfig | None = None, n: int = 520, heading_bias: float = 0.012, scale: float = 1.02,
          corrupt=None, seed: int = 1, sigma: float = 0.03, max_range: float = 8.0, world: World | None = None,
          laps: float = 1.25):
    """Drive the loop 1.25 times (≈ 52 m, a scan every ≈ 10 cm) with a drifting odometer; return
    the SLAM, the truth, the odometry, the result of each scan and the truth at each added scan."""
    world, rng = world or World(seed), np.random.default_rng(seed)
    truth = loop_path(n, laps=laps)
    odom = drifting_odometry(truth, heading_bias, scale)
    slam = Slam2D(config)
    cfg = slam.config.scan
    live = []
    for i, (t, o) in enumerate(zip(truth, odom)):
        ranges = scan_at(world, t, rng, sigma=sigma, max_range=max_range)
        odom_i = o
        if corrupt is not None:
            ranges, odom_i = corrupt(i, ranges, o)
        result = slam.add_scan(i * STEP_NS, Scan.from_ranges(ranges, BEAMS, cfg, MOUNT), odom_i)
        live.append((i, result))
    slam.finish()
    stamps, _ = slam.trajectory()
    return slam, truth, odom, live, truth[(stamps // STEP_NS).astype(int)]


def errors(poses: np.ndarray, truth: np.ndarray) -> np.ndarray:
    # The map frame is the first scan's odometry pose, which is the truth's start here.
    return np.hypot(*(poses[:, :2] - truth[:, :2]).T)


def test_the_loop_closes_and_the_error_after_closure_is_smaller():
    slam, truth, odom, live, truth_at_nodes = drive()
    assert slam.stats.loop_closures >= 1 and slam.stats.loops_rejected == 0
    # The live pose over the ten scans before the first closure, and over the ten after it.
    first = next(i for i, r in live if r.loop_closures)
    live_error = [np.hypot(*(r.pose[:2] - truth[i, :2])) for i, r in live]
    assert np.mean(live_error[first:first + 10]) < 0.5 * np.mean(live_error[first - 10:first])
    _, poses = slam.trajectory()
    err = errors(poses, truth_at_nodes)
    odom_err = np.hypot(*(odom[:, :2] - truth[:, :2]).T)
    assert odom_err.max() > 1.0                    # the odometer alone is metres off by the end
    assert err.mean() < 0.08 and err[-1] < 0.08, (err.mean(), err[-1])

    # Without loop closure (switched off, or a threshold nothing reaches) the same drive ends farther off.
    for no_loops in ({"loop_closure": {"threshold": 1.0}}, {"loop_closure": {"enabled": False}}):
        slam2, *_, truth2 = drive(SlamConfig.model_validate(no_loops))
        assert slam2.stats.loop_closures == 0
        err2 = errors(slam2.trajectory()[1], truth2)
        assert err2[-1] > err[-1] and err2.mean() > err.mean()


def test_closures_beyond_the_priors_drift_are_refused_and_those_within_it_go_in():
    # The drive's odometer drifts metres over 52 m: closures that correct it are beyond a drift of
    # 0.2 % per metre, within one of 10 % per metre (and 3° per metre).
    tight = {"loop_closure": {"drift_per_m": 0.002}}
    loose = {"loop_closure": {"drift_per_m": 0.1, "drift_angle_per_m": math.radians(3.0)}}
    refused, *_, truth_refused = drive(SlamConfig.model_validate(tight))
    assert refused.stats.loop_closures == 0 and refused.stats.loops_beyond_drift >= 1
    taken, *_, truth_taken = drive(SlamConfig.model_validate(loose))
    assert taken.stats.loop_closures >= 1 and taken.stats.loops_beyond_drift == 0
    err_taken, err_refused = errors(taken.trajectory()[1], truth_taken), errors(refused.trajectory()[1], truth_refused)
    assert err_taken.mean() < 0.08 and err_refused[-1] > err_taken[-1] and err_refused.mean() > err_taken.mean()


def test_a_wrongly_offset_prior_is_corrected_by_matching():
    world, rng = World(3), np.random.default_rng(3)
    truth = loop_path(400)[:12]
    slam = Slam2D(SlamConfig.model_validate({"motion_filter": {"distance": 0.0}}))
    cfg = slam.config.scan
    for i in range(10):                             # exact odometry: a good submap to match against
        slam.add_scan(i * STEP_NS, Scan.from_ranges(scan_at(world, truth[i], rng), BEAMS, cfg, MOUNT), truth[i])
    wrong = compose(truth[10], np.array([0.12, -0.09, math.radians(3.0)]))
    result = slam.add_scan(10 * STEP_NS, Scan.from_ranges(scan_at(world, truth[10], rng), BEAMS, cfg, MOUNT), wrong)
    assert result.added
    # 15 cm and 3° off before; along this corridor x is the weakly pinned direction.
    assert np.hypot(*(result.pose[:2] - truth[10, :2])) < 0.05
    assert abs(between(truth[10], result.pose)[2]) < math.radians(0.5)


# Refined towards the odometry (navigate_lidar.yaml's setting, for an odometry whose heading is a
# gyro's: here exact), a gap must still be bridged by the widened search: there is no odometry to
# pull towards then, only the last pose.
@pytest.mark.parametrize("local, heading_bias", [
    ({}, 0.012), ({"refine_towards": "odometry", "rotation_weight": 200, "translation_weight": 5}, 0.0)])
def test_empty_scans_nan_ranges_and_an_odometry_gap_neither_crash_nor_corrupt_the_map(local, heading_bias):
    def corrupt(i, ranges, odom):
        if 100 <= i < 110:
            return np.full_like(ranges, np.inf), odom       # nothing in range
        if 150 <= i < 160:
            ranges = ranges.copy()
            ranges[::3] = np.nan                             # a third of the beams NaN
            return ranges, odom
        if 200 <= i < 215:
            return ranges, None                              # no odometry for 1.5 s
        if i == 215:
            return ranges, odom + np.array([0.0, 0.0, 0.0])
        return ranges, odom

    slam, truth, odom, live, truth_at_nodes = drive(SlamConfig.model_validate({"local": local}), heading_bias=heading_bias,
                                                    corrupt=corrupt)
    assert all(np.all(np.isfinite(r.pose)) for _, r in live)
    assert slam.stats.odometry_gaps == 0 or slam.stats.matched > 0
    err = errors(slam.trajectory()[1], truth_at_nodes)
    assert err.max() < 0.3 and err.mean() < 0.12, (err.max(), err.mean())
    grid = slam.build_map()
    occ = grid.to_occupancy()
    assert np.isfinite(grid.logodds).all()
    # The walls are where the world has them: the outer wall y = -2 (x 3–12), free space at y = 0.
    for x in (3.0, 7.0, 11.0):
        wall = _cell_value(grid, occ, x, -2.0, search=2)
        free = _cell_value(grid, occ, x, 0.0, search=0)
        assert wall > 65 and 0 <= free < 35, (x, wall, free)


def _cell_value(grid, occ, x, y, search: int) -> int:
    r, c = grid.cells(np.array([[x, y]]))[0]
    window = occ[r - search:r + search + 1, c - search:c + search + 1]
    return int(window.max())


def test_map_files_load_back_with_their_dimensions_and_origin(tmp_path):
    occ = np.full((30, 40), -1, np.int8)
    occ[5:25, 5:35] = 0
    occ[10, 20] = 100                         # one occupied cell, 10 rows above the origin
    pgm, meta = write_map(tmp_path / "map", occ, 0.05, (-1.25, 3.5))
    info = yaml.safe_load(meta.read_text())
    assert info["image"] == "map.pgm" and info["resolution"] == 0.05 and info["origin"] == [-1.25, 3.5, 0.0]
    assert pgm.read_bytes().startswith(b"P5")
    back, res, origin = read_map(meta)
    assert back.shape == occ.shape and res == 0.05 and origin == (-1.25, 3.5)
    assert np.array_equal(back, occ) and back[10, 20] == 100
    (tmp_path / "bad.yaml").write_text("image: none.pgm\nresolution: 0.05\n")
    with pytest.raises(MapError, match="bad.yaml: missing origin"):
        read_map(tmp_path / "bad.yaml")


def write_carmen(path, n: int = 520, seed: int = 1, bad_line: bool = False) -> np.ndarray:
    world, rng = World(seed), np.random.default_rng(seed)
    truth = loop_path(n, laps=1.25)
    odom = drifting_odometry(truth, 0.012, 1.02)
    with open(path, "w") as f:
        f.write("# a CARMEN log written by the test\nPARAM robot_front_laser_max 12.0 host 0\n")
        for i, (t, o) in enumerate(zip(truth, odom)):
            ranges = np.nan_to_num(scan_at(world, t, rng, sigma=0.03, max_range=8.0), posinf=81.9)  # no return
            laser = compose(o, MOUNT)
            stamp = 1000.0 + 0.1 * i
            f.write(f"ODOM {o[0]:.4f} {o[1]:.4f} {o[2]:.5f} 0.5 0 0 {stamp:.3f} host {stamp:.3f}\n")
            f.write(f"FLASER {len(ranges)} " + " ".join(f"{r:.3f}" for r in ranges)
                    + f" {laser[0]:.4f} {laser[1]:.4f} {laser[2]:.5f} {o[0]:.4f} {o[1]:.4f} {o[2]:.5f}"
                    + f" {stamp:.3f} host {stamp:.3f}\n")
            if bad_line and i == 5:
                f.write("FLASER 361 1.0 2.0\n")
    return truth


@pytest.mark.parametrize("settings", [[], ["--config", "plugins/slam/indoor.yaml"], ["--config", "indoor"],
                                      ["--config", "indoor", "--config", "visual_odometry"]])
def test_slam_run_on_a_carmen_log_writes_trajectory_and_map(tmp_path, settings):
    from pathlib import Path

    log = tmp_path / "corridor.clf"
    truth = write_carmen(log)
    out = tmp_path / "out"
    r = sojourn("slam", "run", str(log), "-o", str(out), *settings, timeout=120, cwd=Path(__file__).parents[1])
    assert r.returncode == 0, r.stdout
    assert "loop closures" in r.stdout
    summary = yaml.safe_load((out / "summary.yaml").read_text())
    assert summary["scans_in"] == len(truth) and summary["loop_closures"] >= 1
    # The building settings: this log's returns scatter 3 cm about the walls, more than a line
    # neighbourhood's spread allows (lines.max_flatness), so the grid keeps the matches (relaxed to
    # 0.6, the lines took 181 of 259 here and the error went 0.025 → 0.041 m).
    assert 0 <= summary["line_refinements"] < 0.1 * summary["matched"], summary
    rows = np.loadtxt(out / "trajectory.tum")
    assert rows.shape == (summary["scans_added"], 8)
    stamps = np.rint((rows[:, 0] - 1000.0) / 0.1).astype(int)
    err = np.hypot(*(rows[:, 1:3] - truth[stamps, :2]).T)
    if "visual_odometry" in settings:
        # This log's odometry is a wheel odometer's, its heading drifting one way: put beside the
        # matches (the visual odometry's preset) it drags them along, as docs/results.md says.
        assert err.mean() > 0.3, err.mean()
    else:
        assert err.mean() < 0.08, err.mean()
    occ, res, origin = read_map(out / "map.yaml")
    assert res == 0.05 and occ.shape == tuple(summary["map_cells"])
    assert (out / "map.png").stat().st_size > 10_000
    # settings.yaml holds what ran, the presets folded in, and reads back as the same settings.
    from sojourn.plugins.slam.cli import load_config

    ran = load_config(str(out / "settings.yaml"), [])
    assert ran == load_config([x for x in settings if x != "--config"], [])
    assert ran.pose_graph.odometry_beside_matches == ("visual_odometry" in settings)


def test_slam_run_names_a_malformed_carmen_line_and_a_bad_setting(tmp_path):
    log = tmp_path / "bad.clf"
    write_carmen(log, n=20, bad_line=True)
    r = sojourn("slam", "run", str(log), "-o", str(tmp_path / "o"))
    assert r.returncode == 1 and f"{log}:15: malformed FLASER line" in r.stdout, r.stdout
    r = sojourn("slam", "run", str(log), "-o", str(tmp_path / "o"), "--set", "loop_closure.treshold=0.5")
    assert r.returncode == 1 and "loop_closure.treshold" in r.stdout and "Extra inputs" in r.stdout, r.stdout


LAUNCH = """
sigint_timeout_s: 20    # the SLAM saves map.pgm, map.yaml and map.png on stop: slow on a loaded machine
plugins:
  - {name: tf, plugin: tf}
  - name: rover
    plugin: planar_world:PlanarRover
    params: {speed: 2.0, scan_hz: 10}
  - name: slam
    plugin: slam
    params: {map_period_s: 0.5, odometry: ODOMETRY, save_to: SAVE, slam: {motion_filter: {distance: 0.3}}}
"""
# The prior from a topic in a frame TF does not know, map → odom sent to the wheels' odom on TF.
TOPIC_PRIOR_TF_ODOM = "topic, odom_frame: topic_odom, tf_odom_frame: odom"


def _wall_cell(grid: OccupancyGrid) -> int:
    """The highest occupancy near (4, -2) on the arena's outer wall; -1 off the map."""
    row = int((-2.0 - grid.info.origin.position.y) / grid.info.resolution)
    col = int((4.0 - grid.info.origin.position.x) / grid.info.resolution)
    if not (0 <= row < grid.info.height and 0 <= col < grid.info.width):
        return -1
    return int(grid.data[max(row - 2, 0):row + 3, max(col - 2, 0):col + 3].max())


@pytest.mark.parametrize("odometry", ["tf", "topic", TOPIC_PRIOR_TF_ODOM])
def test_slam_plugin_maps_live_and_publishes_pose_path_and_map_to_odom(tmp_path, namespace, port, odometry):
    saved = tmp_path / "saved"
    body = LAUNCH.replace("ODOMETRY", odometry).replace("SAVE", str(saved))
    with launched(tmp_path, namespace, port, body, "tf", "rover", "slam") as run:
        session = run.session
        poses = Collector(session, f"{namespace}/pose", Odometry)
        maps = Collector(session, f"{namespace}/map", OccupancyGrid)
        binary = Collector(session, f"{namespace}/map_binary", OccupancyGrid)
        paths = Collector(session, f"{namespace}/path", Path)
        tf_msgs = Collector(session, f"{namespace}/tf", TFMessage)
        # The map fills in as scans arrive (slower under load): wait until the outer wall
        # (y = -2 in the world, which is the map frame here) is mapped as occupied.
        wait_for(lambda: len(maps) >= 3 and len(paths) >= 10 and _wall_cell(maps.items[-1]) > 65,
                 timeout=45, what="maps, paths and the outer wall in the map")
        tf = TfListener(session, namespace)
        correction = tf.lookup("map", "odom", timeout_s=5)
        assert np.all(np.isfinite(correction.translation))
        pose = poses.items[-1]
        assert pose.header.frame_id == "map" and pose.child_frame_id == "base_link"
        assert pose.pose.covariance[0, 0] > 0
        if odometry == TOPIC_PRIOR_TF_ODOM:
            # map → odom → base_link on TF puts base_link where the SLAM's pose says, at the stamps
            # map → odom was sent for (a scan whose odom → base_link was late gets none, and
            # between two stamps TF interpolates: across a loop closure that is not the pose).
            def sent_at() -> set[int]:
                return {t.header.stamp for m in list(tf_msgs.items) for t in m.transforms
                        if t.header.frame_id == "map" and t.child_frame_id == "odom"}
            checked = 0
            for p in [p for p in list(poses.items)[-20:] if p.header.stamp in sent_at()][-5:]:
                on_tf = tf.lookup("map", "base_link", p.header.stamp, timeout_s=1)
                xy = np.array([p.pose.pose.position.x, p.pose.pose.position.y])
                assert np.linalg.norm(on_tf.translation[:2] - xy) < 0.02, (on_tf.translation, xy)
                checked += 1
            assert checked, "map → odom never on TF at a pose's stamp"
        grid = maps.items[-1]
        assert grid.header.frame_id == "map" and grid.info.resolution == 0.05
        assert set(np.unique(binary.items[-1].data)) <= {0, 100}
        assert np.any(grid.data > 65) and np.any((grid.data >= 0) & (grid.data < 35))
        assert _wall_cell(grid) > 65
        path = paths.items[-1]
        assert len(path.poses) >= 10 and path.header.frame_id == "map"
        stamps = [p.header.stamp for p in path.poses]
        assert stamps == sorted(stamps)
        time.sleep(0.2)
    assert "Traceback" not in run.out, run.out
    # On stop the map and the trajectory were saved, and they load back.
    occ, res, _ = read_map(saved / "map.yaml")
    assert res == 0.05 and (occ == 100).any() and (saved / "map.png").exists()
    assert len(np.loadtxt(saved / "trajectory.tum")) >= 10


def test_an_odometry_beside_the_matches_pulls_the_graph_towards_it_only_when_asked():
    # Off (the default), a matched step's factor is the match's alone and the scans undo the
    # odometry's drifting heading; on (visual_odometry.yaml), the odometry's factor goes in beside
    # it, one more factor per matched step, and the solution leans part of the way to the odometry.
    def heading_error(p, t):
        return abs(math.remainder(p[2] - t[2], math.tau))

    runs = {}
    for beside in (False, True):
        config = SlamConfig.model_validate({"loop_closure": {"enabled": False},
                                            "pose_graph": {"odometry_beside_matches": beside}})
        slam, truth, odom, _, at = drive(config, n=200, laps=0.5, heading_bias=0.03)
        _, poses = slam.trajectory()
        runs[beside] = (heading_error(poses[-1], at[-1]), slam.graph.isam.getFactorsUnsafe().size(),
                        slam.stats.matched)
    odometry_error = heading_error(odom[-1], truth[-1])
    (off, off_factors, matched), (on, on_factors, _) = runs[False], runs[True]
    assert off < 0.2 * odometry_error and off < on < odometry_error, (off, on, odometry_error)
    assert on_factors - off_factors == matched > 50, runs
    # The shipped presets layer: each later file's settings over the earlier's, --set over both.
    from sojourn.plugins.slam.cli import load_config

    both = load_config(["indoor", "visual_odometry"], ["local.lines.min_matched=0.3"])
    assert both.local.refine_with == "lines" and both.pose_graph.odometry_beside_matches
    assert both.local.lines.min_matched == 0.3 and both.local.lines.neighbours == 6


def test_refining_towards_an_exact_heading_keeps_it_where_matches_are_poor():
    """Sparse, noisy returns (a rock field seen by a 2D LiDAR, not a corridor) with an odometry whose
    heading is exact (a gyro's) but whose distance is 2 % long: refined towards the search's pose the
    heading wanders with each poor match; refined towards the odometry it keeps the gyro's."""
    def sparse(i, ranges, odom):
        keep = np.zeros_like(ranges, dtype=bool)
        keep[::24] = True
        return np.where(keep, ranges + np.random.default_rng(i).normal(0, 0.08, len(ranges)), np.inf), odom

    def heading_error(refine_towards):
        config = SlamConfig.model_validate({"local": {"refine_towards": refine_towards, "rotation_weight": 200},
                                            "loop_closure": {"threshold": 1.0}})
        slam, *_, truth = drive(config, n=200, heading_bias=0.0, corrupt=sparse)
        poses = slam.trajectory()[1]
        return np.degrees(np.abs([between(t, p)[2] for t, p in zip(truth, poses)])).mean()

    by_search, by_odometry = heading_error("search"), heading_error("odometry")
    assert by_odometry < 0.2 and by_odometry < 0.5 * by_search, (by_odometry, by_search)


def test_a_match_that_trades_heading_for_position_gets_a_well_conditioned_covariance():
    """What crashed the SLAM on nav_sparse: a match among one or two rocks, x and θ almost fully
    correlated and x unpinned; the diagonal cap kept the correlation and gtsam could not factor
    it. Bounded by its eigenvalues it stays symmetric positive definite, within the floor and cap."""
    import gtsam

    from sojourn.plugins.slam.matching import _MAX_SIGMA, LocalMatchConfig, _bounded
    from sojourn.plugins.slam.pose_graph import PoseGraph, PoseGraphConfig

    c = LocalMatchConfig()
    floor = np.diag([c.min_sigma_xy ** 2, c.min_sigma_xy ** 2, c.min_sigma_theta ** 2])
    a = np.array([1.0, 0.0, 0.05])                       # x and θ move together
    raw = 400.0 * np.outer(a, a) + np.diag([1e-8, 1e-4, 1e-8])
    cov = _bounded(raw + floor, floor)
    unit = np.diag(1 / _MAX_SIGMA)
    w = np.linalg.eigvalsh(unit @ cov @ unit)
    assert np.allclose(cov, cov.T) and w.min() >= (c.min_sigma_xy / _MAX_SIGMA[0]) ** 2 * (1 - 1e-9)
    assert w.max() <= 1 + 1e-9 and np.all(np.sqrt(np.diag(cov)) <= _MAX_SIGMA + 1e-9)
    graph = PoseGraph(PoseGraphConfig())                 # and the solver takes it
    graph.add_node(np.zeros(3))
    graph.update()
    graph.add_node(np.array([0.2, 0.0, 0.0]))
    graph.add_between(0, 1, np.array([0.2, 0.0, 0.0]), cov)
    graph.update()
    assert np.allclose(graph.pose(1), [0.2, 0.0, 0.0], atol=1e-6)
    assert isinstance(gtsam.noiseModel.Gaussian.Covariance(cov), gtsam.noiseModel.Gaussian)


def test_the_closures_errors_read_at_once_are_gtsams_and_a_wrong_one_is_removed():
    """The loop closures' whitened errors computed together from the poses equal gtsam's factor by
    factor, at turns on both sides of ±π; and a closure that contradicts the rest is removed by the
    check after solving, the good ones kept."""
    from sojourn.plugins.slam.pose_graph import PoseGraph, PoseGraphConfig

    rng = np.random.default_rng(5)
    truth = [np.zeros(3)]
    for _ in range(30):
        truth.append(compose(truth[-1], np.array([0.5, 0.0, 0.4])))     # a circle: headings wrap past ±π
    graph = PoseGraph(PoseGraphConfig())
    for i, t in enumerate(truth):
        graph.add_node(t + rng.normal(0, 0.02, 3))
        if i:
            graph.add_between(i - 1, i, between(truth[i - 1], truth[i]) + rng.normal(0, 0.01, 3),
                              np.diag([0.02, 0.02, 0.01]) ** 2)
    cov = np.array([[4e-4, 1e-4, 1e-5], [1e-4, 9e-4, 2e-5], [1e-5, 2e-5, 1e-4]])
    pairs = [(0, 15), (3, 20), (5, 28), (10, 30)]
    for a, b in pairs:
        graph.add_loop(a, b, between(truth[a], truth[b]) + rng.normal(0, 0.01, 3), cov)
    graph.add_loop(2, 25, between(truth[2], truth[25]) + np.array([1.5, -1.0, 0.6]), cov)   # wrong
    graph.update(extra_iterations=3)
    errors = graph.loop_errors()
    assert np.allclose(errors, [graph.loop_error(k) for k in range(len(graph.loops))], rtol=1e-9, atol=1e-9)
    assert errors[-1] > 5 * errors[:-1].max()
    assert np.allclose(graph.loop_errors(2), errors[:2])

    slam = Slam2D(SlamConfig())
    slam.graph = graph
    slam._solve_loops()
    assert slam.stats.loops_rejected == 1 and [(a, b) for a, b, _ in graph.loops] == pairs
    assert np.allclose(graph.loop_errors(), [graph.loop_error(k) for k in range(4)], rtol=1e-9, atol=1e-9)


def test_the_odometry_scale_is_learnt_from_the_matches():
    """Wheels 5 % long among round pillars (no corridor to slide along): with the estimate on, the
    scale the matches say converges on 1/1.05 and the odometry's steps are shortened by it; off,
    it stays 1. Loop closure is off, so only local SLAM could have learnt it."""
    def learnt(estimate: bool) -> float:
        config = SlamConfig.model_validate({
            "local": {"refine_towards": "odometry", "rotation_weight": 200, "translation_weight": 5},
            "loop_closure": {"threshold": 1.0},
            "odometry_scale": {"estimate": estimate, "evidence": "all_matches"}})
        slam, *_ = drive(config, n=400, heading_bias=0.0, scale=1.05, world=pillar_field(1, 100), laps=1.0)
        assert slam.stats.matched > 150
        return slam.odometry_scale.value

    assert learnt(False) == 1.0
    assert abs(learnt(True) - 1 / 1.05) < 0.015


def test_odometry_scale_evidence_weighs_by_how_well_the_match_pins_the_travel():
    from sojourn.plugins.slam.odometry_scale import OdometryScale, OdometryScaleConfig

    c = OdometryScaleConfig(estimate=True, memory=1e6)
    pinned, loose = OdometryScale(c), OdometryScale(c)
    step = np.array([0.2, 0.0, 0.0])
    for _ in range(200):                  # 40 m of matches that say 10 % shorter
        pinned.observe(step, np.array([0.18, 0.0, 0.0]), np.diag([0.02, 0.02]) ** 2)
        # the same match but pinned only across the travel: it says little about the distance
        loose.observe(step, np.array([0.18, 0.0, 0.0]), np.diag([1.0, 0.02]) ** 2)
    assert abs(pinned.value - 0.9) < 0.01        # the prior at 1 keeps a little
    assert abs(loose.value - 1.0) < 0.03 and loose.value < 1.0
    turn = OdometryScale(c)               # turning on the spot says nothing of the distance
    turn.observe(np.array([0.01, 0.0, 0.3]), np.array([0.0, 0.0, 0.3]), np.diag([0.02, 0.02]) ** 2)
    assert turn.observations == 0 and turn.value == 1.0
    wild = OdometryScale(c)               # kept within its bounds
    for _ in range(100):
        wild.observe(step, np.array([0.5, 0.0, 0.0]), np.diag([0.02, 0.02]) ** 2)
    assert wild.value == c.bounds[1]
    assert np.allclose(pinned.scaled(np.array([1.0, 2.0, 0.5])), [pinned.value, 2 * pinned.value, 0.5])


# -- ROS bags (rosbags writes them; the CLI reads them back) ---------------------------------------

def _write_bag(path, kind: str, odometry: str = "odom", n: int = 160):
    """The corridor loop's first n scans as a real bag: LaserScan on /scan (frame `laser`, 0.2 m
    ahead of base_link on /tf_static) and the odometry as nav_msgs/Odometry on /odom or as
    odom → base_link on /tf."""
    from rosbags.typesys import Stores, get_typestore

    ros1 = kind == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:   # the Noetic store has no tf2_msgs; ROS 1 bags carry each type's definition
        from rosbags.typesys import get_types_from_msg
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = ts.types
    if ros1:
        from rosbags.rosbag1 import Writer
        writer, serialize = Writer(path), ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        writer = Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP)
        serialize = ts.serialize_cdr

    def header(ns: int, frame: str):
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return T["std_msgs/msg/Header"](**({"seq": 0} if ros1 else {}), stamp=stamp, frame_id=frame)

    def quat(yaw: float):
        return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def transform(ns, parent, child, x, y, yaw):
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(ns, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0),
                                                       rotation=quat(yaw)))

    world, rng = World(1), np.random.default_rng(1)
    truth = loop_path(520, laps=1.25)[:n]
    odom = drifting_odometry(truth, 0.004, 1.01)
    with writer:
        conns = {}
        for topic, msgtype in (("/scan", "sensor_msgs/msg/LaserScan"), ("/tf_static", "tf2_msgs/msg/TFMessage"),
                               ("/odom" if odometry == "odom" else "/tf",
                                "nav_msgs/msg/Odometry" if odometry == "odom" else "tf2_msgs/msg/TFMessage")):
            conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            conns[msgtype] = msgtype
        def put(topic, ns, msg):
            writer.write(conns[topic], ns, serialize(msg, msg.__msgtype__))
        put("/tf_static", 1, T["tf2_msgs/msg/TFMessage"](transforms=[transform(1, "base_link", "laser", *MOUNT)]))
        for i, (t, o) in enumerate(zip(truth, odom)):
            ns = (i + 1) * STEP_NS
            ranges = scan_at(world, t, rng, sigma=0.03, max_range=8.0)
            put("/scan", ns, T["sensor_msgs/msg/LaserScan"](
                header=header(ns, "laser"), angle_min=float(BEAMS[0]), angle_max=float(BEAMS[-1]),
                angle_increment=float(BEAMS[1] - BEAMS[0]), time_increment=0.0, scan_time=0.1, range_min=0.05,
                range_max=8.0, ranges=ranges.astype(np.float32), intensities=np.zeros(0, np.float32)))
            if odometry == "odom":
                point = T["geometry_msgs/msg/Point"](x=float(o[0]), y=float(o[1]), z=0.0)
                pose = T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](position=point, orientation=quat(float(o[2]))),
                    covariance=np.zeros(36))
                zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
                twist = T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=np.zeros(36))
                put("/odom", ns, T["nav_msgs/msg/Odometry"](header=header(ns, "odom"), child_frame_id="base_link",
                                                             pose=pose, twist=twist))
            else:
                put("/tf", ns, T["tf2_msgs/msg/TFMessage"](
                    transforms=[transform(ns, "odom", "base_link", float(o[0]), float(o[1]), float(o[2]))]))
    return truth


@pytest.mark.parametrize("kind, odometry", [("ros1", "odom"), ("sqlite3", "tf"), ("mcap", "odom")])
def test_slam_run_reads_ros_bags(tmp_path, kind, odometry):
    bag = tmp_path / ("run.bag" if kind == "ros1" else "run")
    truth = _write_bag(bag, kind, odometry)
    out = tmp_path / "out"
    run = sojourn("slam", "run", str(bag), "-o", str(out), timeout=120)
    assert run.returncode == 0, run.stdout
    est = np.loadtxt(out / "trajectory.tum")
    # The map frame is the first scan's odometry pose, which is the truth's start here.
    at = np.interp(est[:, 0], (np.arange(len(truth)) + 1) * 0.1, truth[:, 0]), \
        np.interp(est[:, 0], (np.arange(len(truth)) + 1) * 0.1, truth[:, 1])
    err = np.hypot(est[:, 1] - at[0], est[:, 2] - at[1])
    assert len(est) > 50 and err.mean() < 0.1, (len(est), err.mean())


def test_slam_run_on_a_bag_names_the_topics_it_has(tmp_path):
    bag = tmp_path / "run.bag"
    _write_bag(bag, "ros1", "odom", n=5)
    run = sojourn("slam", "run", str(bag), "-o", str(tmp_path / "out"), "--scan", "/base_scan")
    assert run.returncode == 1 and "no topic '/base_scan' in the bag" in run.stdout
    assert "/scan (sensor_msgs/msg/LaserScan)" in run.stdout and "/odom (nav_msgs/msg/Odometry)" in run.stdout
    run = sojourn("slam", "run", str(bag), "-o", str(tmp_path / "out"), "--odom", "/scan")
    assert run.returncode == 1 and "is sensor_msgs/msg/LaserScan, not" in run.stdout


def test_a_grazing_beam_leaves_the_wall_ahead_of_its_end_occupied():
    # A wall along y = 1 seen first head-on, then by a beam grazing it at 3°: the grazing beam
    # crosses the wall's own cells before the one it ends in; within hit_margin of its end they
    # are not freed (with no margin they are, and the wall erodes ahead of the scanner).
    wall = np.column_stack([np.arange(0.0, 6.0, 0.02), np.full(300, 1.0 + 0.013)])
    graze_end = np.array([[4.0 + 0.013, 1.013]])
    for margin, eroded in ((0.2, False), (0.0, True)):
        grid = ProbabilityGrid(GridConfig(hit_margin=margin))
        for x in np.arange(0.0, 6.0, 0.5):
            grid.insert(np.array([x, 0.0]), wall[np.abs(wall[:, 0] - x) < 0.3])
        on_wall = np.array([[graze_end[0, 0] - 0.12, 1.013]])                  # 0.12 m short of the end

        def p():
            r, c = grid.cells(on_wall)[0]
            return grid.probability()[r, c]

        before = p()
        origin = graze_end[0] - 19.0 * np.array([math.cos(math.radians(3)), math.sin(math.radians(3))])
        grid.insert(origin, graze_end)
        after = p()
        assert before > 0.6 and (after < before - 0.01) == eroded, (margin, before, after)


def _match_along_corridor(margin: float, at: int) -> float:
    """Build a submap from 25 scans at their true poses along office()'s corridor, match the scan
    after next from its true pose with no pull towards it: how far along the corridor the match moves."""
    from sojourn.plugins.slam.matching import LocalMatchConfig, refine

    submap, hits, true = _truth_submap_and_next_scan(at, 25, grid=GridConfig(hit_margin=margin), skip=4)
    free = LocalMatchConfig(translation_weight=0, rotation_weight=0)
    pose, _ = refine(submap.field(1.0), hits, true, true, free)
    return float(np.dot(pose[:2] - true[:2], [math.cos(true[2]), math.sin(true[2])]))


def test_matches_along_a_corridor_are_pulled_less_short_with_the_hit_margin():
    # Without the hit margin the walls ahead erode and a match comes about 1 cm short of the truth
    # on average (up to 6 cm): along a corridor the matches then shrink the map as a short odometry
    # would. The margin halves it (20 places round the loop).
    places = range(0, 2000, 100)
    with_margin = np.array([_match_along_corridor(0.2, at) for at in places])
    without = np.array([_match_along_corridor(0.0, at) for at in places])
    assert without.mean() < -0.007, without
    assert abs(with_margin.mean()) < 0.6 * abs(without.mean()), (with_margin.mean(), without.mean())
    assert np.abs(with_margin).mean() < 0.8 * np.abs(without).mean()


def test_a_biased_odometry_round_an_office_loop_keeps_the_walls_straight():
    # office(): a 102 m loop of corridor; the odometry's heading drifts 0.3°/m and its distance is
    # 3 % long (the case). The SLAM's long walls stay within a few cm of a line over 30 m,
    # the trajectory within decimetres of the truth where the odometry ends metres off.
    from pathlib import Path

    from sojourn.plugins.slam.cli import load_config

    indoor = load_config(str(Path(__file__).parents[1] / "plugins/slam/indoor.yaml"), [])
    row = office_slam(indoor, 0, 0.3, 1.03)
    _, _, truth, _ = office_loop(0)
    # The first node is the map's origin and stays there through the loop closures (issue 14's
    # "turns about its start" is an early heading error carried round, not the origin moving).
    assert np.allclose(row["first"], truth[0], atol=1e-4), (row["first"], truth[0])
    odom = drifting_odometry(truth, math.radians(0.3), 1.03)
    assert np.hypot(*(odom[-1, :2] - truth[-1, :2])) > 5.0
    assert row["loops"] >= 1
    # With the building settings (indoor.yaml: the lines refine the matches, and teach the scale):
    # walls 0.005 m, start-frame 0.017 m, SE(2)-fitted 0.014 m here (2026-12-23; with the lines
    # required at half the scan's points 0.017, 0.039, 0.021 m); the defaults (the grid alone) 0.030,
    # 0.149, 0.058 m.
    assert row["wall"] < 0.02, row
    assert row["mean"] < 0.035 and row["aligned"] < 0.03, row


def test_the_lines_hold_the_heading_round_a_corner_where_the_scan_sees_mostly_what_its_submap_has_not():
    # Nearing the first corridor's end the scans see round the corner, which their submap has not
    # seen: 14–45 % of their points meet a line. The lines must still make those matches, or the
    # grid's refinement (whose heading is the odometry's, drifting 0.3°/m) turns the local chain:
    # 0.76° on this seed with the lines required at half the points, 0.1° now.
    from pathlib import Path

    from sojourn.plugins.slam.cli import load_config

    indoor = load_config(str(Path(__file__).parents[1] / "plugins/slam/indoor.yaml"), [])
    world, path, truth, _ = office_loop(4)
    odom = drifting_odometry(truth, math.radians(0.3), 1.03)
    rng = np.random.default_rng(4)
    slam = Slam2D(indoor)
    heading_error = []
    for i in range(900):                                   # round the first corner, at scans 740–800
        ranges = scan_at(world, path[i], rng, mount=MOUNT, sigma=0.01, max_range=30.0)
        if slam.add_scan(i * STEP_NS, Scan.from_ranges(ranges, BEAMS, indoor.scan, MOUNT), odom[i]).added:
            heading_error.append(math.remainder(slam.nodes[-1].local[2] - truth[i, 2], math.tau))
    slam.finish()
    assert math.degrees(abs(math.remainder(odom[899, 2] - truth[899, 2], math.tau))) > 10
    assert math.degrees(np.abs(heading_error).max()) < 0.25, np.degrees(heading_error)
    assert slam.stats.line_refinements > 0.95 * slam.stats.matched, slam.stats


def _truth_submap_and_next_scan(at: int, scans: int, every: int = 4, grid: GridConfig | None = None, skip: int = 0):
    """``scans`` scans along office()'s corridor inserted into one submap (``grid``) at their true
    poses (a scan every ``every`` poses from pose ``at``), and the next scan (``skip`` poses
    further) with its true pose."""
    from sojourn.plugins.slam.submaps import Submap

    world, path, truth, _ = office_loop(0)
    rng = np.random.default_rng(at)
    cfg = SlamConfig()

    def scan(k):
        return Scan.from_ranges(scan_at(world, path[k], rng, mount=MOUNT, sigma=0.01), BEAMS, cfg.scan, MOUNT)

    submap = Submap(0, 0, truth[at], ProbabilityGrid(grid or GridConfig()))
    for n, k in enumerate(range(at, at + scans * every, every)):
        s = scan(k)
        submap.insert(n, truth[k], s.hits, s.misses, s.origin)
    k = at + scans * every + skip
    return submap, scan(k).hits, truth[k]


@pytest.mark.parametrize("scans", [1, 25])
def test_a_match_to_the_returns_lines_is_not_pulled_short_as_the_grids_is(scans):
    # The grid's ridge leans towards a wall's observed side, so a match against it comes short of
    # the truth along the corridor, most against a young submap; the lines through the submap's own
    # returns carry no such lean (12 places round the loop, no pull towards the truth).
    from sojourn.plugins.slam.lines import LineMatchConfig, refine_to_lines
    from sojourn.plugins.slam.matching import LocalMatchConfig, refine

    grid_along, line_along, line_heading = [], [], []
    for at in range(0, 1900, 160):
        submap, hits, true = _truth_submap_and_next_scan(at, scans)
        along = np.array([math.cos(true[2]), math.sin(true[2])])
        pose, _ = refine(submap.field(1.0), hits, true, true, LocalMatchConfig(translation_weight=0, rotation_weight=0))
        grid_along.append((pose[:2] - true[:2]) @ along)
        # The matcher itself, without the SLAM's gates (the share of points on lines, the move
        # from the grid's optimum): a young submap has lines at only part of the scan's points.
        found = refine_to_lines(submap.line_map(LineMatchConfig(min_matched=0.0)), hits, true, true, 0.0, 0.0)
        assert found is not None
        line_along.append((found[0][:2] - true[:2]) @ along)
        line_heading.append(math.remainder(found[0][2] - true[2], math.tau))
    grid_along, line_along = np.array(grid_along), np.array(line_along)
    if scans == 1:
        assert grid_along.mean() < -0.03, grid_along
    assert abs(line_along.mean()) < 0.5 * abs(grid_along.mean()), (line_along.mean(), grid_along.mean())
    assert abs(np.mean(line_heading)) < math.radians(0.02), np.degrees(line_heading)


def test_a_line_match_recovers_an_offset_start_and_refuses_a_scan_that_matches_nothing():
    from sojourn.plugins.slam.lines import LineMap, LineMatchConfig, refine_to_lines
    from sojourn.plugins.slam.scan import voxel_filter

    submap, hits, true = _truth_submap_and_next_scan(400, 10)
    lines = submap.line_map(LineMatchConfig())
    # From a start a few cm and a fraction of a degree off (what the grid's refinement leaves), the
    # same optimum as from the truth.
    best = refine_to_lines(lines, hits, true, true, 0.0, 0.0)[0]
    found = refine_to_lines(lines, hits, true + [0.03, -0.02, math.radians(0.4)], true, 0.0, 0.0)
    assert found is not None
    assert np.hypot(*(found[0][:2] - best[:2])) < 0.005 and abs(found[0][2] - best[2]) < math.radians(0.02), (found[0], best)
    assert np.hypot(*(best[:2] - true[:2])) < 0.05 and abs(best[2] - true[2]) < math.radians(0.05), (best, true)
    assert refine_to_lines(lines, hits + 50.0, true, true, 0.0, 0.0) is None     # nothing within reach
    assert refine_to_lines(LineMap(np.zeros((2, 2)), LineMatchConfig()), hits, true, true, 0.0, 0.0) is None
    # The submap keeps one point per voxel, the mean of the returns in it, negative cells included.
    pts = voxel_filter(np.array([[0.01, 0.01], [0.02, 0.02], [0.3, 0.3], [-0.51, 0.2], [-0.52, 0.21]]), 0.025)
    assert sorted(map(tuple, np.round(pts, 3))) == [(-0.515, 0.205), (0.015, 0.015), (0.3, 0.3)]
    # Lines are fitted as scan points meet them: in whatever order, the same lines as all at once.
    eager = LineMap(lines.points, LineMatchConfig())
    eager._fit(np.arange(len(lines.points)))
    lazy = LineMap(lines.points, LineMatchConfig())
    for part in np.array_split(np.random.default_rng(2).permutation(len(lines.points)), 7):
        lazy._fit(np.concatenate([part, part[:3]]))
    assert lazy._fitted.all() and lazy.usable.any() and not lazy.usable.all()
    for a in ("usable", "centre"):
        assert np.array_equal(getattr(lazy, a), getattr(eager, a)), a
    assert np.allclose(np.abs(np.einsum("ij,ij->i", lazy.normal, eager.normal)), 1.0)


def test_loop_closure_searches_run_beside_the_scans_and_change_nothing_but_when_they_run():
    # The searches run on their own thread and their closures enter `latency` scans later, so the
    # result is the same with the thread and without, and a scan is not held up by a search.
    import threading

    class SlowSearches(Slam2D):
        """Each search takes 0.3 s longer (a big submap, a slow machine): what the scans must not wait for."""
        searches_on: set = set()

        def _search(self, *job):
            SlowSearches.searches_on.add(threading.current_thread().name)
            time.sleep(0.3)
            return super()._search(*job)

    def run(background: bool, cls=Slam2D):
        config = SlamConfig.model_validate({"loop_closure": {"background": background, "latency": 5}})
        slam = cls(config)
        world, rng = World(1), np.random.default_rng(1)
        truth = loop_path(520, laps=1.25)
        odom = drifting_odometry(truth, 0.012, 1.02)
        took = []
        for i, (t, o) in enumerate(zip(truth, odom)):
            searches = len(slam._searches)
            t0 = time.perf_counter()
            slam.add_scan(i * STEP_NS, Scan.from_ranges(scan_at(world, t, rng, sigma=0.03, max_range=8.0), BEAMS,
                                                        slam.config.scan, MOUNT), o)
            if len(slam._searches) > searches:       # this scan started a search (and none was due)
                took.append(time.perf_counter() - t0)
        slam.finish()
        return slam, took

    on, _ = run(True)
    off, _ = run(False)
    assert on.stats.loop_closures >= 1 and on.stats.loop_searches > 20
    assert on.stats.loop_closures == off.stats.loop_closures and on.stats.loop_searches == off.stats.loop_searches
    assert np.array_equal(on.trajectory()[1], off.trajectory()[1])

    slow, took = run(True, SlowSearches)
    assert SlowSearches.searches_on and all(name.startswith("loop-closure") for name in SlowSearches.searches_on)
    assert len(took) > 5 and np.median(took) < 0.15, took       # the scan did not wait for its 0.3 s search
    assert np.array_equal(slow.trajectory()[1], on.trajectory()[1])


def test_branch_and_bound_finds_the_best_pose_an_exhaustive_search_finds():
    # Loop closure's search is exact for its score: the same best as scoring every angle and cell
    # of the window, from a guess 0.2 m and 2° off the truth (and nothing above a score none reach).
    from sojourn.plugins.slam.matching import BranchAndBound, transform
    from sojourn.plugins.slam.scan import spread_subsample

    submap, hits, true = _truth_submap_and_next_scan(600, 20)
    field = submap.field(1.0)
    points = spread_subsample(hits, 200)
    guess = true + np.array([0.2, -0.15, math.radians(2.0)])
    window, turn = 0.35, math.radians(4.0)
    bnb = BranchAndBound(field, depth=4, window_cells=int(math.ceil(window / field.res)))
    found = bnb.search(points, guess, window, turn, 0.0)
    assert found is not None
    pose, score = found
    assert np.hypot(*(pose[:2] - true[:2])) < 0.08 and abs(pose[2] - true[2]) < math.radians(0.5), (pose, true)

    # Every pose of the window, scored as the search scores it: the cell each point falls in.
    w = int(math.ceil(window / field.res))
    reach = float(np.hypot(points[:, 0], points[:, 1]).max())
    step = math.acos(1 - field.res ** 2 / (2 * reach ** 2))
    n_ang = int(math.ceil(turn / step))
    base = bnb.levels[0].reshape(bnb.shape)
    best = -1.0
    for a in guess[2] + np.arange(-n_ang, n_ang + 1) * step:
        xy = transform(np.array([guess[0], guess[1], a]), points)
        rc = np.floor((xy[:, ::-1] - bnb.origin[::-1]) / field.res).astype(int)
        for dr in range(-w, w + 1):
            for dc in range(-w, w + 1):
                best = max(best, base[rc[:, 0] + dr, rc[:, 1] + dc].sum() / (255.0 * len(points)))
    assert score == pytest.approx(best, abs=1e-12), (score, best)
    assert bnb.search(points, guess, window, turn, best + 1e-9) is None
