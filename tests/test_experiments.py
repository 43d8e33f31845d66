"""`sojourn experiment`: every combination and the loop-closure search, on a recording of the
planar corridor world written here (ground truth, two odometries, a wide and a narrow scanner)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import sojourn
from planar_world import World, compose, drifting_odometry, loop_path
from sojourn.core.recording import McapRecorder, read_messages
from sojourn.core.tf import to_msg
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.evaluator.experiments import derive, sweep, sweep_markdown, table_markdown, table_rows
from sojourn.plugins.slam.slam import SlamConfig
from sojourn.schemas import Header, LaserScan, Odometry, Pose, Quaternion, TFMessage, Vector3
from sojourn.schemas.nav import PoseWithCovariance

NS = 100_000_000           # a scan every 0.1 s
WIDE = np.linspace(-math.pi / 2, math.pi / 2, 361)
NARROW = np.linspace(-math.pi / 4, math.pi / 4, 181)


def odometry_msg(stamp: int, frame: str, p) -> Odometry:
    pose = Pose(position=Vector3(x=float(p[0]), y=float(p[1])), orientation=Quaternion.from_yaw(float(p[2])))
    return Odometry(header=Header(stamp=stamp, frame_id=frame), child_frame_id="base_link",
                    pose=PoseWithCovariance(pose=pose))


def scan_msg(stamp: int, frame: str, beams: np.ndarray, ranges: np.ndarray, range_max: float) -> LaserScan:
    return LaserScan(header=Header(stamp=stamp, frame_id=frame), angle_min=float(beams[0]), angle_max=float(beams[-1]),
                     angle_increment=float(beams[1] - beams[0]), range_min=0.1, range_max=range_max,
                     ranges=ranges.astype(np.float32))


def write_corridor(path, seed: int = 1):
    """1.25 laps: a LiDAR-like scan and a narrow, short 'RGB-D' one; a drifting wheel odometry
    and a better 'visual' one (the keys a mission recording has); ``seed``: the scans' noise."""
    world, rng = World(1), np.random.default_rng(seed)
    truth = loop_path(520, laps=1.25)
    wheel = drifting_odometry(truth, 0.012, 1.02)
    visual = drifting_odometry(truth, 0.003, 1.005)
    mount = np.array([0.2, 0.0, 0.0])
    with McapRecorder(path) as rec:
        rec.write("r/tf_static", TFMessage(transforms=[to_msg("base_link", "laser", 0, RigidTransform.from_pose2d(*mount))]), 0)
        for i, (t, w, v) in enumerate(zip(truth, wheel, visual)):
            stamp = (i + 1) * NS
            rec.write("r/ground_truth", odometry_msg(stamp, "world", t), stamp)
            rec.write("r/odom", odometry_msg(stamp, "odom", w), stamp)
            rec.write("r/stereo/odom", odometry_msg(stamp, "visual_odom", v), stamp)
            sensor = compose(t, mount)
            wide = world.cast(sensor[:2], WIDE + sensor[2], 8.0) + rng.normal(0, 0.03, len(WIDE))
            rec.write("r/scan", scan_msg(stamp, "laser", WIDE, wide, 8.0), stamp)
            narrow = world.cast(t[:2], NARROW + t[2], 6.0) + rng.normal(0, 0.03, len(NARROW))
            rec.write("r/rgbd_scan", scan_msg(stamp, "base_link", NARROW, narrow, 6.0), stamp)
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return write_corridor(tmp_path_factory.mktemp("exp") / "corridor.mcap")


def test_every_combination_runs_and_the_slam_beats_the_odometer(recording):
    streams = derive(recording)
    assert set(streams.scans) == {"lidar", "rgbd"} and set(streams.odometry) == {"wheel", "visual"}
    assert any("as recorded" in n for n in streams.notes)
    rows = table_rows(streams, SlamConfig())
    assert len(rows) == 6
    means = [r.report.norm.mean for r in rows]
    assert means == sorted(means)                       # best to worst, as Table 7.10
    alone = {r.odom: r.report.norm.mean for r in rows if r.scan is None}
    assert alone["wheel"] > alone["visual"] > 0.1
    for r in rows:
        if r.scan:
            # Every SLAM run beats the drifting odometer; the LiDAR ones beat the odometry they used.
            # (The narrow scanner can lose to the good odometry along this corridor, as the thesis's
            # RGB-D did.)
            assert r.report.norm.mean < alone["wheel"], r.name
            if r.scan == "lidar":
                assert r.report.norm.mean < alone[r.odom], r.name
            assert r.info["added"] > 100
    md = table_markdown(rows)
    assert "| LiDAR and visual odometry |" in md and "0.2348" in md and "4.0421" in md   # the thesis beside


def test_the_runs_on_one_odometry_take_that_odometrys_settings(recording):
    # The visual odometry's rows run with its own SLAM settings (plugins/slam/visual_odometry.yaml:
    # its factor beside each match's); the others' are left as they were.
    from sojourn.plugins.slam.cli import load_config

    streams = derive(recording)
    plain = {r.name: r.report.norm.mean for r in table_rows(streams, SlamConfig())}
    beside = load_config("visual_odometry", [])
    assert beside.pose_graph.odometry_beside_matches and not SlamConfig().pose_graph.odometry_beside_matches
    chosen = {r.name: r.report.norm.mean for r in table_rows(streams, SlamConfig(), per_odometry={"visual": beside})}
    for name, mean in chosen.items():
        if "visual" in name and name != "Visual odometry":
            assert mean != plain[name], name
        else:
            assert mean == plain[name], name


def test_the_sweep_fills_its_grid_and_picks_the_least_mean_plus_sigma(recording):
    streams = derive(recording)
    values = sweep(streams, "lidar", "wheel", [0.5, 1.0], [3.0], SlamConfig())
    assert values.shape == (2, 1, 2) and np.all(values > 0)
    # A threshold no match reaches closes no loop: the error can only be worse than with closures.
    assert values[1, 0, 0] > values[0, 0, 0]
    text, best = sweep_markdown(values, [0.5, 1.0], [3.0])
    assert best == (0.5, 3.0) and "threshold 0.5" in text and "radius 3 m" in text


def test_experiment_sweep_command_runs_the_odometrys_own_settings(recording, tmp_path):
    # `sojourn experiment sweep --odom visual` searches with the visual odometry's settings, as the
    # table's rows on it run (plugins/slam/visual_odometry.yaml).
    from sojourn.plugins.slam.cli import load_config

    out = tmp_path / "sweep"
    r = sojourn("experiment", "sweep", str(recording), "--scan", "lidar", "--odom", "visual", "--thresholds", "0.5",
                "--radii", "3", "-o", str(out), timeout=300)
    assert r.returncode == 0, r.stdout
    got = json.loads((out / "sweep.json").read_text())
    streams = derive(recording)
    own = sweep(streams, "lidar", "visual", [0.5], [3.0], load_config("visual_odometry", []))
    plain = sweep(streams, "lidar", "visual", [0.5], [3.0], SlamConfig())
    assert got["mean"][0][0] == pytest.approx(own[0, 0, 0], abs=1e-9) and own[0, 0, 0] != plain[0, 0, 0]


def test_experiment_table_command_writes_the_tables_and_plots(recording, tmp_path):
    out = tmp_path / "out"
    r = sojourn("experiment", "table", str(recording), "-o", str(out), timeout=300)
    assert r.returncode == 0, r.stdout
    assert "LiDAR and odometer" in r.stdout
    table = (out / "table.md").read_text()
    assert "| # | Combination | x̄ [m] | σ [m] | improvement x̄ [m]" in table
    assert table.count("| x̄ |") == 6                    # the per-axis tables, one per row
    results = json.loads((out / "results.json").read_text())
    assert {x["combination"] for x in results} >= {"LiDAR and odometer", "Odometer", "Visual odometry"}
    assert (out / "lidar_and_odometer_trajectory.png").stat().st_size > 10_000
    assert "the visual odometry's runs over them `visual_odometry`" in table       # the settings each row ran with
    bad = sojourn("experiment", "table", str(recording), "-o", str(out), "--set", "loop_closure.radius=3")
    assert bad.returncode == 1 and "loop_closure.radius" in bad.stdout
    bad = sojourn("experiment", "table", str(recording), "-o", str(out), "--odometry-config", "gyro=indoor")
    assert bad.returncode == 1 and "--odometry-config 'gyro=indoor'" in bad.stdout


def test_the_table_over_seeds_gives_each_rows_spread(recording, tmp_path):
    out = tmp_path / "seeds"
    for seed, source in enumerate([recording, write_corridor(tmp_path / "other.mcap", seed=2)]):
        (out / f"seed_{seed}").mkdir(parents=True)
        (out / f"seed_{seed}" / "mission.mcap").write_bytes(source.read_bytes())
    r = sojourn("experiment", "table", "--seeds", "2", "-o", str(out), timeout=600)
    assert r.returncode == 0, r.stdout
    assert "seed 0: reusing" in r.stdout and "seed 1: reusing" in r.stdout    # nothing driven again
    runs = {label: {x["combination"]: x for x in json.loads((out / label / "results.json").read_text())}
            for label in ("seed_0", "seed_1")}
    table = (out / "table.md").read_text()
    row = next(line for line in table.splitlines() if "| LiDAR and odometer |" in line).split("|")
    each = [runs[label]["LiDAR and odometer"]["norm"]["mean"] for label in ("seed_0", "seed_1")]
    assert row[3].strip() == "2" and float(row[4]) == pytest.approx(np.mean(each), abs=1e-4)
    assert float(row[5]) == pytest.approx(np.std(each, ddof=1), abs=1e-4)
    assert [float(row[-3]), float(row[-2])] == pytest.approx(each, abs=1e-4)
    assert each[0] != each[1]                       # the seeds' noise made two different runs
    assert json.loads((out / "results.json").read_text()).keys() == {"seed_0", "seed_1"}
    missing = sojourn("experiment", "table", "--seeds", "1", "--first-seed", "5", "--launch", str(tmp_path / "no.yaml"),
                      "-o", str(out))
    assert missing.returncode == 1 and "no launch file" in missing.stdout
    assert sojourn("experiment", "table", "-o", str(out)).returncode == 1


def test_the_seeds_drive_takes_the_launch_files_param_overrides(tmp_path, port):
    launch = tmp_path / "ticks.yaml"
    launch.write_text(
        f"name: ticks\nnamespace: ticks\nbus: {{listen: ['tcp/127.0.0.1:{port}']}}\n"
        "args: {seed: 0, slip_seed: 1, out: none.mcap, maps: none}\n"
        "plugins:\n"
        "  - {name: ticker, plugin: 'fixture_plugins:Ticker', params: {period_s: 5.0}}\n"
        "  - {name: recorder, plugin: recorder, params: {output: '${out}'}}\n")
    out = tmp_path / "seeds"
    r = sojourn("experiment", "table", "--seeds", "1", "-o", str(out), "--launch", str(launch), "--for", "3",
                "--launch-set", "ticker.period_s=0.1", timeout=120)
    # The drive ran with the override (5 s between ticks otherwise: none in 3 s); the table then
    # names what such a recording lacks.
    recording = out / "seed_0" / "mission.mcap"
    ticks = sum(1 for _ in read_messages(recording, ["ticks/tick"])) if recording.exists() else 0
    assert ticks >= 10, r.stdout
    assert r.returncode == 1 and "ground_truth" in r.stdout
    bad = sojourn("experiment", "table", "--seeds", "1", "-o", str(tmp_path / "bad"), "--launch", str(launch),
                  "--for", "3", "--launch-set", "nobody.period_s=1", timeout=120)
    assert bad.returncode == 1 and "nobody.period_s" in (tmp_path / "bad" / "seed_0" / "launch.log").read_text()


def test_the_rgbd_scans_can_be_made_again_from_the_recorded_clouds(tmp_path):
    """A recording from before a change to pointcloud_to_scan: its recorded rgbd_scan (a face 5 m
    ahead) is what the table takes, unless asked to make the scans again from its clouds (the face
    is 3 m ahead there); without clouds that is an error naming the topic."""
    from sojourn.schemas import PointCloud

    rng = np.random.default_rng(0)
    path = tmp_path / "old.mcap"
    with McapRecorder(path) as rec:
        rec.write("r/tf_static", TFMessage(transforms=[to_msg("base_link", "laser", 0, RigidTransform.identity())]), 0)
        for i in range(5):
            stamp = (i + 1) * NS
            pose = (0.1 * i, 0.0, 0.0)
            rec.write("r/ground_truth", odometry_msg(stamp, "world", pose), stamp)
            rec.write("r/odom", odometry_msg(stamp, "odom", pose), stamp)
            rec.write("r/scan", scan_msg(stamp, "laser", WIDE, np.full(len(WIDE), 4.0), 8.0), stamp)
            rec.write("r/rgbd_scan", scan_msg(stamp, "base_link", NARROW, np.full(len(NARROW), 5.0), 6.0), stamp)
            face = np.column_stack([np.full(4000, 3.0), rng.uniform(-1, 1, 4000), rng.uniform(0.1, 0.4, 4000)])
            rec.write("r/points", PointCloud(header=Header(stamp=stamp, frame_id="base_link"),
                                             points=face.astype(np.float32)), stamp)

    def hits(streams):
        return np.vstack([s.hits for _, s in streams.scans["rgbd"]])

    assert np.median(np.hypot(*hits(derive(path)).T)) == pytest.approx(5.0, abs=0.01)     # 5 m on every beam
    again = derive(path, rgbd_from_clouds=True)
    assert len(again.scans["rgbd"]) == 5 and np.median(hits(again)[:, 0]) == pytest.approx(3.0, abs=0.03)
    with pytest.raises(ValueError, match="no r/points"):
        derive(write_corridor(tmp_path / "no_clouds.mcap"), rgbd_from_clouds=True)
    r = sojourn("experiment", "table", str(tmp_path / "no_clouds.mcap"), "--rgbd-from-clouds", "-o", str(tmp_path / "o"))
    assert r.returncode == 1 and "no r/points" in r.stdout
