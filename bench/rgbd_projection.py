#!/usr/bin/env python
"""The RGB-D rows of the experiment table under other projections of the depth cloud: the drive of
a recording (its ground truth and odometries), the depth camera re-rendered along it, the
pointcloud_to_scan stages with each projection, and the SLAM on each scan stream.

    .venv/bin/python bench/rgbd_projection.py runs/demo/mission.mcap [--seeds 0,1,2]
        [--reduce percentile:50,nearest,nearest@0.05]   # @F: a random fraction F first (the thesis: 0.05)

At the live run's noise seed (0, the camera's default) the default projection's rows
(``percentile:50``) match the experiment table of a recording made with today's stages (`make
demo`'s) to the digit, so the table shows what the projection alone changes, and across seeds how
much the depth noise's draw alone moves the rows. Needs the world the recording was made in (--world, default: the packaged one).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

from sojourn.core.transforms import RigidTransform
from sojourn.plugins.depth_camera import DepthCamera, DepthRenderer
from sojourn.plugins.evaluator.experiment_cli import odometry_settings
from sojourn.plugins.evaluator.experiments import ODOM_NAMES, derive, slam_on
from sojourn.plugins.evaluator.metrics import evaluate
from sojourn.plugins.mars_world.world import build_meshes, load_world, raycasting_scene
from sojourn.plugins.pointcloud_to_scan import PointCloudToScan, obstacle_points
from sojourn.plugins.pointcloud_to_scan.projection import project, to_scan
from sojourn.plugins.slam.scan import Scan
from sojourn.plugins.slam.slam import SlamConfig
from sojourn.schemas import Header


def projections(spec: str) -> dict[str, tuple[dict, float | None]]:
    """'nearest@0.05,percentile:25' → {name: (ScanConfig update, random_fraction or None: the default's)}."""
    out = {}
    for item in spec.split(","):
        projection, _, fraction = item.partition("@")
        kind, _, value = projection.partition(":")
        out[item] = ({"reduce": kind} | ({"percentile": float(value)} if value else {}),
                     float(fraction) if fraction else None)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording")
    ap.add_argument("--seeds", default="0,1,2", help="depth noise seeds (the camera's default is 0)")
    ap.add_argument("--reduce", default="percentile:50,nearest,percentile:25", help="projections to compare: KIND[:PERCENTILE][@FRACTION], @ a random fraction before the grid")
    ap.add_argument("--world", default=None, help="world YAML (default: the depth camera's default)")
    a = ap.parse_args()
    streams = derive(a.recording)
    truth, config = streams.truth, SlamConfig()
    # Each odometry's runs with the settings the experiment table gives them (the visual odometry's preset).
    per_odometry = odometry_settings([], [])
    base = PointCloudToScan.Params()
    # Validated, so that a misspelt projection is an error, not a silent percentile.
    variants = {name: (type(base.scan).model_validate({**base.scan.model_dump(), **u}),
                       base.downsample.random_fraction if f is None else f)
                for name, (u, f) in projections(a.reduce).items()}
    stages = {f: base.model_copy(update={"downsample": base.downsample.model_copy(update={"random_fraction": f})})
              for f in {f for _, f in variants.values()}}
    stamps = [s for s, _ in streams.scans.get("rgbd", [])] or list(truth.stamps[::50])
    stamps = [s for s in stamps if truth.stamps[0] <= s <= truth.stamps[-1]]
    camera = DepthCamera.Params(**({"world": a.world} if a.world else {}))
    scene = raycasting_scene(build_meshes(load_world(camera.world)))
    bearings = to_scan(np.zeros(base.scan.beams, np.float32), base.scan, Header()).bearings()  # the beams' own
    odoms = list(streams.odometry)
    print(f"{len(stamps)} frames along {a.recording}; rows: mean ‖P_err‖ (m) of RGB-D + "
          + " / RGB-D + ".join(ODOM_NAMES[o] for o in odoms))
    print(f"{'seed':>4}  " + "".join(f"{name:>24}" for name in variants))
    for seed in [int(s) for s in a.seeds.split(",")]:
        renderer = DepthRenderer(scene, camera.model_copy(update={"seed": seed}))
        # One plugin per down-sampling, each with its generators from their seeds, as a live run's.
        rngs = {f: (np.random.default_rng(p.ground.seed), np.random.default_rng(p.downsample.seed))
                for f, p in stages.items()}
        scans = {name: [] for name in variants}
        t0 = time.perf_counter()
        for stamp in stamps:
            pose = truth.at(np.array([stamp]))
            _, points = renderer.render(RigidTransform(pose.positions[0], pose.orientations[0]))
            obstacles = {f: obstacle_points(points, renderer.base_from_optical, p, *rngs[f]) for f, p in stages.items()}
            for name, (cfg, f) in variants.items():
                scans[name].append((stamp, Scan.from_ranges(project(obstacles[f], cfg), bearings, config.scan,
                                                            np.zeros(3), cfg.range_min, cfg.range_max)))
        cells = []
        for name in variants:
            with_scans = dataclasses.replace(streams, scans={"rgbd": scans[name]})
            errors = [evaluate(truth, slam_on(with_scans, "rgbd", o, per_odometry.get(o, config))[0],
                               anchor="estimate").norm.mean
                      for o in odoms]
            cells.append(" / ".join(f"{e:.4f}" for e in errors))
        print(f"{seed:>4}  " + "".join(f"{c:>24}" for c in cells) + f"   ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
