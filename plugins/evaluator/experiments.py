"""The thesis's Chapter 7 as commands: every sensor combination on one recording, and the search
for the best loop-closure parameters.

One pass over the recording derives every input (``derive``): the ground truth, the wheel
odometry, the LiDAR scans, the RGB-D scans (the ``pointcloud_to_scan`` stages on each recorded
cloud) and the visual odometry (``StereoOdometry`` on each recorded stereo pair), in this process
and with the plugins' own code and default settings, so a run is the same on any machine. Then
each combination is a SLAM run (``Slam2D``) on one scan stream with one odometry, evaluated
against the ground truth by ``evaluate`` with ``anchor="estimate"``: each trajectory from its
own start (the visual odometry starts at its first image). The SLAM trajectory evaluated is the
optimised one of the scans it added, at the end of the run.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from sojourn.plugins.evaluator.metrics import Report, evaluate
from sojourn.plugins.evaluator.trajectory import Trajectory
from sojourn.plugins.slam.scan import Scan
from sojourn.plugins.slam.slam import Slam2D, SlamConfig, for_files
from sojourn.plugins.slam.sources import PoseTrack

#: The thesis's Table 7.10 (mean and σ of ‖P_err‖, m), for the rows we reproduce.
THESIS = {("lidar", "visual"): (0.2348, 0.1188), ("lidar", "wheel"): (0.2627, 0.1368),
          ("rgbd", "wheel"): (0.6464, 0.2411), ("rgbd", "visual"): (0.8467, 0.4301),
          (None, "visual"): (1.7932, 1.1578), (None, "wheel"): (4.0421, 3.0835)}
SCAN_NAMES = {"lidar": "LiDAR", "rgbd": "RGB-D"}
ODOM_NAMES = {"wheel": "odometer", "visual": "visual odometry"}


@dataclass
class Streams:
    """Everything the experiments need, derived from one recording."""
    truth: Trajectory
    odometry: dict[str, PoseTrack]                  # "wheel", "visual"
    scans: dict[str, list[tuple[int, Scan]]]        # "lidar", "rgbd": (stamp, scan in base_link)
    notes: list[str] = field(default_factory=list)


def planar_trajectory(track: PoseTrack, name: str) -> Trajectory:
    return Trajectory.from_planar(track.stamps, np.column_stack([track.xy, track.theta]), name=name)


# -- deriving the inputs -------------------------------------------------------------------------

def derive(path: str | Path, config: SlamConfig | None = None, namespace: str | None = None,
           progress: Callable[[str], None] | None = None, rgbd_from_clouds: bool = False) -> Streams:
    """One pass over a figure-eight recording (keys under ``namespace``, default: the one of its
    ground_truth key). The RGB-D scans are the recorded ``rgbd_scan`` where there is one, unless
    ``rgbd_from_clouds``: then they are made again from the recorded clouds by today's
    ``pointcloud_to_scan`` (what a drive now would record, without driving it again)."""
    from sojourn.core.recording import read_messages
    from sojourn.core.tf import insert
    from sojourn.core.tf_buffer import TransformBuffer
    from sojourn.plugins.slam.sources import mcap_topics, planar_pose, sensor_planar

    config = config or SlamConfig()
    topics = mcap_topics(path)
    truth_key = next((k for k in sorted(topics) if k.endswith("/ground_truth")), None)
    if truth_key is None:
        raise ValueError(f"{path}: no */ground_truth topic: the experiments need the ground truth")
    ns = namespace or truth_key.rsplit("/", 1)[0]
    keys = {name: f"{ns}/{name}" for name in ("ground_truth", "odom", "scan", "points", "left/image_raw",
                                              "right/image_raw", "left/camera_info", "right/camera_info",
                                              "tf_static", "rgbd_scan", "stereo/odom")}
    # What a live run made (launch/mission.yaml records it) is taken as it is; otherwise it is
    # made here from the raw clouds and images.
    if rgbd_from_clouds:
        if keys["points"] not in topics:
            raise ValueError(f"{path}: no {keys['points']}: the RGB-D scans cannot be made again without the clouds")
        del keys["rgbd_scan"]
    elif keys["rgbd_scan"] in topics:
        del keys["points"]
    if keys["stereo/odom"] in topics:
        for k in ("left/image_raw", "right/image_raw", "left/camera_info", "right/camera_info"):
            del keys[k]
    missing = [k for k in ("odom", "scan") if keys[k] not in topics]
    if missing:
        raise ValueError(f"{path}: no {', '.join(keys[k] for k in missing)}")
    buffer = TransformBuffer()
    gt, wheel, lidar = [], [], []
    rgbd = RgbdScans(config)
    visual = VisualTrack()
    recorded_rgbd, recorded_visual = [], []
    count, t0 = 0, time.monotonic()

    def in_base(msg) -> Scan:   # a LaserScan in its own frame, as a Scan in base_link
        return Scan.from_ranges(msg.ranges, msg.bearings(), config.scan,
                                sensor_planar(buffer, msg.header.frame_id, "base_link"), msg.range_min, msg.range_max)

    for key, _, log_time, msg in read_messages(path, [k for k in keys.values() if k in topics]):
        count += 1
        if progress and count % 20000 == 0:
            progress(f"read {count} messages ({time.monotonic() - t0:.0f} s)")
        stamp = getattr(getattr(msg, "header", None), "stamp", 0) or log_time
        if key == keys["tf_static"]:
            insert(buffer, msg, static=True)
        elif key == keys["ground_truth"]:
            gt.append((stamp, msg))
        elif key == keys["odom"]:
            wheel.append((stamp, *planar_pose(msg)))
        elif key == keys["scan"]:
            lidar.append((stamp, in_base(msg)))
        elif key == keys.get("points"):
            rgbd.add(stamp, msg, buffer)
        elif key == keys.get("rgbd_scan"):
            recorded_rgbd.append((stamp, in_base(msg)))
        elif key == keys["stereo/odom"]:
            recorded_visual.append((stamp, *planar_pose(msg)))
        else:
            visual.add(key.rsplit("/", 2)[-2:], stamp, msg, buffer)
    truth = Trajectory.from_arrays(
        [s for s, _ in gt], [(m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z) for _, m in gt],
        [(m.pose.pose.orientation.x, m.pose.pose.orientation.y, m.pose.pose.orientation.z, m.pose.pose.orientation.w)
         for _, m in gt], frame="world", name="ground truth")
    odometry = {"wheel": _track(wheel)}
    scans = {"lidar": lidar}
    notes = [f"{len(lidar)} LiDAR scans, {len(wheel)} wheel odometry samples"]
    if recorded_visual:
        odometry["visual"] = _track(recorded_visual)
        notes.append(f"visual odometry as recorded ({len(recorded_visual)} poses on {keys['stereo/odom']})")
    elif visual.poses:
        odometry["visual"] = _track(visual.poses)
        notes.append(f"visual odometry on {visual.frames} stereo pairs, {visual.rejected} rejected, "
                     f"{1e3 * visual.seconds / max(visual.frames, 1):.1f} ms per pair")
    if recorded_rgbd:
        scans["rgbd"] = recorded_rgbd
        notes.append(f"{len(recorded_rgbd)} RGB-D scans as recorded on {keys['rgbd_scan']}")
    elif rgbd.scans:
        scans["rgbd"] = rgbd.scans
        notes.append(f"{len(rgbd.scans)} RGB-D scans, {1e3 * rgbd.seconds / len(rgbd.scans):.1f} ms per cloud")
    return Streams(truth, odometry, scans, notes)


def _track(rows: list[tuple[int, float, float, float]]) -> PoseTrack:
    rows.sort(key=lambda r: r[0])
    return PoseTrack(np.array([r[0] for r in rows], dtype=np.int64), np.array([r[1:] for r in rows]).reshape(-1, 3))


class RgbdScans:
    """The pointcloud_to_scan stages, with its default params, on each recorded cloud."""

    def __init__(self, config: SlamConfig):
        from sojourn.plugins.pointcloud_to_scan import PointCloudToScan

        self.p = PointCloudToScan.Params()
        self.config = config
        self.ground_rng = np.random.default_rng(self.p.ground.seed)
        self.sample_rng = np.random.default_rng(self.p.downsample.seed)
        self.scans: list[tuple[int, Scan]] = []
        self.seconds = 0.0

    def add(self, stamp: int, msg, buffer) -> None:
        from sojourn.plugins.pointcloud_to_scan import obstacle_points
        from sojourn.plugins.pointcloud_to_scan.projection import project, to_scan
        from sojourn.schemas import Header

        t = time.perf_counter()
        p = self.p
        points = obstacle_points(msg.points, buffer.lookup(p.base_frame, msg.header.frame_id), p,
                               self.ground_rng, self.sample_rng)
        scan = to_scan(project(points, p.scan), p.scan, Header(stamp=stamp, frame_id=p.base_frame))
        self.scans.append((stamp, Scan.from_ranges(scan.ranges, scan.bearings(), self.config.scan, np.zeros(3),
                                                   scan.range_min, scan.range_max)))
        self.seconds += time.perf_counter() - t


class VisualTrack:
    """StereoOdometry, with its default settings, on each recorded pair: base_link's planar pose
    in the visual odometry's frame (base_link at the first pair)."""

    def __init__(self):
        self.pending: dict[int, dict] = {}
        self.infos: dict[str, object] = {}
        self.vo = None
        self.base_from_cam = None
        self.poses: list[tuple[int, float, float, float]] = []
        self.frames = self.rejected = 0
        self.seconds = 0.0

    def add(self, parts: list[str], stamp: int, msg, buffer) -> None:
        side, kind = parts
        if kind == "camera_info":
            self.infos.setdefault(side, msg)
            return
        self.pending.setdefault(stamp, {})[side] = msg
        pair = self.pending[stamp]
        if len(pair) < 2 or len(self.infos) < 2:
            return
        del self.pending[stamp]
        for old in [s for s in self.pending if s < stamp]:     # halves that can no longer pair
            del self.pending[old]
        self._process(stamp, pair["left"], pair["right"], buffer)

    def _process(self, stamp: int, left, right, buffer) -> None:
        from sojourn.core.transforms import yaw_from_quat
        from sojourn.plugins.visual_odometry.odometry import StereoOdometry
        from sojourn.plugins.visual_odometry.rig import StereoRig, base_pose

        if self.vo is None:
            self.vo = StereoOdometry(StereoRig.from_infos(self.infos["left"], self.infos["right"]))
            self.base_from_cam = buffer.lookup("base_link", left.header.frame_id)
        t = time.perf_counter()
        result = self.vo.process_frame(_grey(left), _grey(right), stamp * 1e-9)
        self.seconds += time.perf_counter() - t
        self.frames += 1
        self.rejected += not result.accepted
        base = base_pose(self.base_from_cam, result.pose)
        self.poses.append((stamp, base.translation[0], base.translation[1], yaw_from_quat(base.rotation)))


def _grey(img) -> np.ndarray:
    return np.asarray(img.data, dtype=np.uint8).reshape(img.height, img.width)


# -- running the combinations ---------------------------------------------------------------------

def slam_on(streams: Streams, scan: str, odom: str, config: SlamConfig) -> tuple[Trajectory, dict]:
    """The SLAM on one scan stream with one odometry (scans before the odometry starts skipped)."""
    track = streams.odometry[odom]
    slam = Slam2D(for_files(config))
    t = time.perf_counter()
    for stamp, s in streams.scans[scan]:
        pose = track.at(stamp)
        if pose is None and not slam.nodes:
            continue
        slam.add_scan(stamp, s, pose)
    slam.finish()
    wall = time.perf_counter() - t
    stamps, poses = slam.trajectory()
    if len(stamps) < 2:
        raise ValueError(f"the SLAM on {scan} + {odom} added {len(stamps)} scans: nothing to evaluate")
    est = Trajectory.from_planar(stamps, poses, frame="map", name=f"{SCAN_NAMES[scan]} + {ODOM_NAMES[odom]}")
    info = {"added": len(stamps), "loop_closures": slam.stats.loop_closures, "seconds": wall,
            "map": slam.build_map()}
    return est, info


@dataclass
class Row:
    scan: str | None
    odom: str
    report: Report
    info: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        odom = ODOM_NAMES[self.odom]
        return f"{SCAN_NAMES[self.scan]} and {odom}" if self.scan else odom[0].upper() + odom[1:]


def table_rows(streams: Streams, config: SlamConfig, progress: Callable[[str], None] | None = None,
               per_odometry: dict[str, SlamConfig] | None = None) -> list[Row]:
    """Every combination's row; the SLAM runs on an odometry in ``per_odometry`` take its settings."""
    per_odometry = per_odometry or {}
    rows = []
    for odom in streams.odometry:
        rows.append(Row(None, odom, evaluate(streams.truth, planar_trajectory(streams.odometry[odom], odom),
                                             anchor="estimate")))
    jobs = [(scan, odom) for scan in streams.scans for odom in streams.odometry]
    for (scan, odom), (est, info) in zip(jobs, _parallel(_slam_job, [(streams, s, o, per_odometry.get(o, config))
                                                                       for s, o in jobs])):
        rows.append(Row(scan, odom, evaluate(streams.truth, est, anchor="estimate"), info))
        if progress:
            progress(f"{rows[-1].name}: mean ‖P_err‖ {rows[-1].report.norm.mean:.3f} m")
    return sorted(rows, key=lambda r: r.report.norm.mean)


def _slam_job(args):
    streams, scan, odom, config = args
    return slam_on(streams, scan, odom, config)


def _parallel(fn, jobs: list, progress: Callable[[int, int, float], None] | None = None) -> list:
    """``fn`` over ``jobs`` on the cores there are (fork: the children share the derived data)."""
    import multiprocessing as mp

    workers = max(1, min(len(jobs), os.cpu_count() or 1))
    if workers == 1 or len(jobs) == 1:
        return [fn(j) for j in jobs]
    global _JOBS
    _JOBS = (fn, jobs)
    out = [None] * len(jobs)
    start = time.monotonic()
    with mp.get_context("fork").Pool(workers) as pool:
        for done, (i, result) in enumerate(pool.imap_unordered(_run_indexed, range(len(jobs))), 1):
            out[i] = result
            if progress:
                progress(done, len(jobs), time.monotonic() - start)
    return out


_JOBS = None


def _run_indexed(i: int):
    fn, jobs = _JOBS
    return i, fn(jobs[i])


def table_markdown(rows: list[Row]) -> str:
    """The thesis's Table 7.10: mean and σ of ‖P_err‖, and the improvement over the odometry used."""
    alone = {r.odom: r.report for r in rows if r.scan is None}
    lines = ["| # | Combination | x̄ [m] | σ [m] | improvement x̄ [m] | improvement σ [m] | thesis x̄ [m] | thesis σ [m] |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for i, r in enumerate(rows, 1):
        n = r.report.norm
        ref = alone.get(r.odom) if r.scan else None
        imp = (f"{ref.norm.mean - n.mean:.4f} | {ref.norm.std - n.std:.4f}") if ref else "– | –"
        th = THESIS.get((r.scan, r.odom))
        ths = f"{th[0]:.4f} | {th[1]:.4f}" if th else "– | –"
        lines.append(f"| {i}. | {r.name} | {n.mean:.4f} | {n.std:.4f} | {imp} | {ths} |")
    return "\n".join(lines)


def seeds_markdown(runs: dict[str, list[Row]]) -> str:
    """Table 7.10 over several runs (seeds): each combination's x̄ of ‖P_err‖ as its mean over the
    runs, the spread of that x̄ across them (σ, min–max), each run's x̄, and the mean of the
    runs' σ; the thesis's figures beside. Ordered by the mean."""
    by: dict[tuple, list[Row]] = {}
    for rows in runs.values():
        for r in rows:
            by.setdefault((r.scan, r.odom), []).append(r)
    labels = list(runs)
    lines = ["| # | Combination | runs | x̄ mean [m] | x̄ σ across runs [m] | x̄ min–max [m] | σ mean [m] | "
             "thesis x̄ [m] | thesis σ [m] | " + " | ".join(f"{label} x̄" for label in labels) + " |",
             "|---|---|---:|---:|---:|---|---:|---:|---:|" + "---:|" * len(labels)]
    order = sorted(by.items(), key=lambda kv: np.mean([r.report.norm.mean for r in kv[1]]))
    for i, ((scan, odom), rows) in enumerate(order, 1):
        means = np.array([r.report.norm.mean for r in rows])
        each = {label: next((r.report.norm.mean for r in runs[label] if (r.scan, r.odom) == (scan, odom)), None)
                for label in labels}
        th = THESIS.get((scan, odom))
        ths = f"{th[0]:.4f} | {th[1]:.4f}" if th else "– | –"
        lines.append(f"| {i}. | {rows[0].name} | {len(rows)} | {means.mean():.4f} | {means.std(ddof=1) if len(rows) > 1 else 0:.4f} "
                     f"| {means.min():.4f}–{means.max():.4f} | {np.mean([r.report.norm.std for r in rows]):.4f} | {ths} | "
                     + " | ".join("–" if v is None else f"{v:.4f}" for v in each.values()) + " |")
    return "\n".join(lines)


def axes_markdown(row: Row) -> str:
    """One of Tables 7.4–7.9: mean and σ of P_err,x, P_err,y and ‖P_err‖."""
    r = row.report
    return "\n".join([f"**{row.name}** ({r.samples} poses, {r.distance_m:.1f} m)", "",
                      "| [m] | P_err,x | P_err,y | ‖P_err‖ |", "|---|---:|---:|---:|",
                      f"| x̄ | {r.x.mean:.4f} | {r.y.mean:.4f} | {r.norm.mean:.4f} |",
                      f"| σ | {r.x.std:.4f} | {r.y.std:.4f} | {r.norm.std:.4f} |"])


# -- the loop-closure parameter search -------------------------------------------------------------

def sweep(streams: Streams, scan: str, odom: str, thresholds: list[float], radii: list[float],
          config: SlamConfig, progress: Callable[[int, int, float], None] | None = None) -> np.ndarray:
    """Mean and σ of ‖P_err‖ for each (threshold, radius): an array thresholds × radii × 2."""
    jobs = []
    for t in thresholds:
        for r in radii:
            c = config.model_copy(deep=True)
            c.loop_closure.threshold, c.loop_closure.search_radius = float(t), float(r)
            jobs.append((streams, scan, odom, c))
    results = _parallel(_sweep_job, jobs, progress)
    return np.array(results).reshape(len(thresholds), len(radii), 2)


def _sweep_job(args):
    streams, scan, odom, config = args
    est, _ = slam_on(streams, scan, odom, config)
    r = evaluate(streams.truth, est, anchor="estimate")
    return r.norm.mean, r.norm.std


def sweep_markdown(values: np.ndarray, thresholds: list[float], radii: list[float]) -> tuple[str, tuple[float, float]]:
    """Tables 7.2–7.3 (mean, then σ, threshold by radius) and the chosen cell: the least mean + σ."""
    out = []
    for k, what in ((0, "x̄ [m]"), (1, "σ [m]")):
        out += [f"{what} of ‖P_err‖ | " + " | ".join(f"radius {r:g} m" for r in radii),
                "---|" + "|".join("---:" for _ in radii)]
        for i, t in enumerate(thresholds):
            out.append(f"threshold {t:g} | " + " | ".join(f"{values[i, j, k]:.4f}" for j in range(len(radii))))
        out.append("")
    i, j = np.unravel_index(np.argmin(values.sum(axis=2)), values.shape[:2])
    best = (float(thresholds[i]), float(radii[j]))
    out.append(f"Chosen: threshold {best[0]:g}, radius {best[1]:g} m (least x̄ + σ: "
               f"{values[i, j, 0]:.4f} + {values[i, j, 1]:.4f} m)")
    return "\n".join(out), best
