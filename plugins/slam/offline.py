"""``sojourn slam run``: the SLAM on a recording or a CARMEN log, as fast as it goes, to files.

Writes into the output folder: ``trajectory.tum`` (the optimised pose of every scan added),
``map.pgm`` + ``map.yaml`` (map_server format), ``map.png`` (the map with the trajectory, and the
ground truth where the recording has one), ``summary.yaml`` (counts and timings) and
``settings.yaml`` (every setting the run used).
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import yaml

from sojourn.plugins.slam.mapfile import write_map
from sojourn.plugins.slam.pose_graph import between
from sojourn.plugins.slam.slam import Slam2D, SlamConfig, for_files
from sojourn.plugins.slam.sources import PoseTrack, carmen_scans, mcap_scans, mcap_topics, read_odometry

CARMEN_SUFFIXES = (".clf", ".log", ".carmen", ".gfs")


def scan_source(path: Path, config: SlamConfig, scan_key: str | None, odom_key: str | None):
    """The reader for ``path``'s format: a CARMEN log, a ROS 1 or ROS 2 bag, or a sojourn recording."""
    from sojourn.plugins.slam.rosbag_source import is_rosbag, rosbag_scans

    if path.suffix.lower() in CARMEN_SUFFIXES:
        return carmen_scans(path, config.scan)
    if is_rosbag(path):
        return rosbag_scans(path, config.scan, scan_key, odom_key)
    if not path.exists():
        raise ValueError(f"{path}: no such file or bag folder")
    return mcap_scans(path, config.scan, scan_key, odom_key)


def ground_truth(path: Path, truth_key: str | None) -> PoseTrack | None:
    """The recording's ground truth (``truth_key``, or a topic ending in /ground_truth), if any."""
    from sojourn.plugins.slam.rosbag_source import is_rosbag

    if path.suffix.lower() in CARMEN_SUFFIXES or is_rosbag(path):
        return None
    topics = mcap_topics(path)
    key = truth_key or next((k for k, t in sorted(topics.items())
                             if t == "sojourn/Odometry" and k.endswith("/ground_truth")), None)
    if key is None:
        return None
    if key not in topics:
        raise ValueError(f"no topic {key!r} in {path}")
    return read_odometry(path, key)


def run(path: str | Path, outdir: str | Path, config: SlamConfig | None = None, scan_key: str | None = None,
        odom_key: str | None = None, truth_key: str | None = None, progress=None) -> dict:
    """Run the SLAM over ``path`` and write the outputs; returns the summary."""
    path, outdir = Path(path), Path(outdir)
    config = config or SlamConfig()
    slam = Slam2D(for_files(config))
    t0 = time.perf_counter()
    first = last = None
    slam_s = 0.0
    for record in scan_source(path, config, scan_key, odom_key):
        first = record.stamp if first is None else first
        last = record.stamp
        t = time.perf_counter()
        result = slam.add_scan(record.stamp, record.scan, record.odom)
        slam_s += time.perf_counter() - t
        if progress and result.added and len(slam.nodes) % 100 == 0:
            progress(f"{len(slam.nodes)} scans added, {slam.stats.loop_closures} loop closures, "
                     f"{(last - first) * 1e-9:.0f} s of data")
    if first is None:
        raise ValueError(f"{path}: no scans")
    slam.finish()
    wall = time.perf_counter() - t0
    grid = write_outputs(slam, outdir, ground_truth(path, truth_key))
    duration = (last - first) * 1e-9
    stats = asdict(slam.stats)
    stats.pop("extra")
    summary = {"input": str(path), "duration_s": round(duration, 3), "wall_s": round(wall, 3),
               "slam_s": round(slam_s, 3), "real_time_factor": round(duration / wall, 2) if wall else None,
               **stats, "map_cells": list(grid.shape), "map_resolution": grid.res}
    (outdir / "summary.yaml").write_text(yaml.safe_dump(summary, sort_keys=False))
    # Every setting the run used, presets and --set folded in: `--config OUTDIR/settings.yaml` repeats it.
    (outdir / "settings.yaml").write_text(yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False))
    return summary


def write_outputs(slam: Slam2D, outdir: Path, truth: PoseTrack | None = None):
    """trajectory.tum, map.pgm + map.yaml and map.png (with the truth, if given) of a SLAM run."""
    stamps, poses = slam.trajectory()
    grid = slam.build_map()
    outdir.mkdir(parents=True, exist_ok=True)
    write_trajectory(outdir / "trajectory.tum", stamps, poses)
    write_map(outdir / "map", grid.to_occupancy(), grid.res, tuple(grid.origin))
    plot(outdir / "map.png", grid, stamps, poses, truth)
    return grid


def plot(path: Path, grid, stamps: np.ndarray, poses: np.ndarray, truth: PoseTrack | None) -> None:
    """The map with the SLAM's trajectory, and the ground truth where there is one, as
    ``sojourn eval`` and ``sojourn experiment`` draw theirs."""
    from sojourn.plugins.evaluator import Trajectory
    from sojourn.plugins.evaluator.occupancy_map import GridMap
    from sojourn.plugins.evaluator.plot import trajectories

    slam = Trajectory.from_planar(stamps, poses, frame="map", name="SLAM")
    reference = None
    if truth is not None:
        planar = _truth_in_map(truth, stamps)
        known = np.isfinite(planar).all(axis=1)
        if known.any():
            reference = Trajectory.from_planar(stamps[known], planar[known], frame="map", name="recorded")
    trajectories(path, reference, [slam], GridMap(grid.to_occupancy(), grid.res, tuple(grid.origin)))


def write_trajectory(path: Path, stamps: np.ndarray, poses: np.ndarray) -> None:
    """Planar poses as a TUM file (the evaluator's format: ``sojourn eval``, evo read it)."""
    from sojourn.plugins.evaluator import Trajectory

    Trajectory.from_planar(stamps, poses, frame="map", name="slam").to_tum(path)


def _truth_in_map(truth: PoseTrack, stamps: np.ndarray) -> np.ndarray:
    """Ground truth at the scans' stamps in the map frame, which is the rover's start pose (the
    truth's first sample), as the thesis's Chapter 7 has it."""
    start = truth.at(int(truth.stamps[0]))
    rows = [truth.at(int(s)) for s in stamps]
    return np.array([between(start, r) if r is not None else (np.nan,) * 3 for r in rows])
