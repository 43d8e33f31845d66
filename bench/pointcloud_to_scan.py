"""pointcloud_to_scan benchmark: ms per stage and the points left after each stage, on depth clouds
rendered in process by the depth camera (640×360, the D435 defaults) in the default rock field, at
poses along the figure-eight with the rover sitting on the terrain (its pitch and roll follow the
relief under its wheels; ``sojourn.plugins.pointcloud_to_scan.rendered``).

    .venv/bin/python bench/pointcloud_to_scan.py               # 6 poses × 20 repeats, ~30 s
    .venv/bin/python bench/pointcloud_to_scan.py --quick       # 2 poses × 3 repeats
    .venv/bin/python bench/pointcloud_to_scan.py --thesis      # the thesis's stages (random 5 %, nearest)

Baselines measured in the same run: rendering the frame (the depth camera's own cost, open3d on
every core) and decoding the cloud's message (what the plugin pays to receive it). The stages run
on one core (BLAS threads pinned to 1 before numpy loads); `total` is their wall time, `cpu` the
CPU time of the thread that ran them (without what a busy machine's preemption adds). Ground-truth
labels (the world mesh nearest to each point, the ground being mesh 0) give the share of ground
among the points after each stage.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sojourn.core import codec  # noqa: E402
from sojourn.core.transforms import RigidTransform, rpy_from_quat  # noqa: E402
from sojourn.plugins.pointcloud_to_scan import PointCloudToScan, finite, thesis_stages, transform  # noqa: E402
from sojourn.plugins.pointcloud_to_scan.downsample import grid_average, random_sample  # noqa: E402
from sojourn.plugins.pointcloud_to_scan.ground import remove_ground  # noqa: E402
from sojourn.plugins.pointcloud_to_scan.projection import project  # noqa: E402
from sojourn.plugins.pointcloud_to_scan.rendered import RockField, track_poses  # noqa: E402
from sojourn.plugins.pointcloud_to_scan.roi import crop  # noqa: E402
from sojourn.schemas import Header, PointCloud  # noqa: E402


def timed(fn, *args):
    t = time.perf_counter()
    out = fn(*args)
    return out, (time.perf_counter() - t) * 1e3


def run_stages(points: np.ndarray, base_from_optical: RigidTransform, p, seed: int):
    """The plugin's stages in its order, each timed; returns (ms per stage, clouds after each)."""
    ground_rng, sample_rng = np.random.default_rng([p.ground.seed, seed]), np.random.default_rng([p.downsample.seed, seed])
    ms, clouds = {}, {}
    clouds["input"] = points
    clouds["base_link"], ms["transform"] = timed(lambda q: transform(finite(q), base_from_optical), points)
    (clouds["ground removed"], _), ms["ground"] = timed(remove_ground, clouds["base_link"], p.ground, ground_rng)
    clouds["roi"], ms["roi"] = timed(crop, clouds["ground removed"], p.roi)
    clouds["random"], ms["random"] = timed(random_sample, clouds["roi"], p.downsample.random_fraction, sample_rng)
    clouds["grid"], ms["grid"] = timed(grid_average, clouds["random"], p.downsample.grid_cell_m)
    ranges, ms["project"] = timed(project, clouds["grid"], p.scan)
    return ms, clouds, ranges


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--poses", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--thesis", action="store_true", help="the thesis's stages (a random 5 %% before the grid, the "
                    "nearest point per beam) instead of the defaults")
    a = ap.parse_args()
    if a.quick:
        a.poses, a.repeat = 2, 3
    field = RockField()
    cam, renderer = field.camera, field.renderer
    p = PointCloudToScan.Params()
    if a.thesis:
        p = thesis_stages(p)
    base_from_optical = renderer.base_from_optical

    print(f"pointcloud_to_scan{' (the thesis stages)' if a.thesis else ''}, depth camera {cam.width}x{cam.height}, "
          f"hfov {cam.hfov_deg}°, noise_k {cam.noise_k}; "
          f"median of {a.repeat} runs per pose, ms")
    stages = ["transform", "ground", "roi", "random", "grid", "project"]
    head = f"{'pose':14} {'render':>7} {'decode':>7} " + " ".join(f"{s:>9}" for s in stages) + f" {'total':>7} {'cpu':>6}"
    print(head)
    counts_rows, all_totals, all_render, all_cpu = [], [], [], []
    for name, pose in track_poses(field.world, a.poses):
        render_ms, per_stage, totals, cpu_ms = [], {s: [] for s in stages}, [], []
        for r in range(a.repeat):
            (image, points), t = timed(renderer.render, pose)
            render_ms.append(t)
            payload = codec.encode(PointCloud(header=Header(stamp=1, frame_id=cam.frame_id), points=points))
            _, decode_ms = timed(codec.decode, payload, PointCloud)
            cpu = time.thread_time()
            ms, clouds, ranges = run_stages(points, base_from_optical, p, r)
            cpu_ms.append((time.thread_time() - cpu) * 1e3)
            for s in stages:
                per_stage[s].append(ms[s])
            totals.append(sum(ms.values()))
            per_stage.setdefault("decode", []).append(decode_ms)
        med = {s: float(np.median(v)) for s, v in per_stage.items()}
        all_totals += totals
        all_render += render_ms
        print(f"{name:14} {np.median(render_ms):7.1f} {med['decode']:7.1f} "
              + " ".join(f"{med[s]:9.2f}" for s in stages) + f" {np.median(totals):7.1f} {np.median(cpu_ms):6.1f}")
        all_cpu += cpu_ms
        counts_rows.append((name, pose, {k: len(v) for k, v in clouds.items()},
                            {k: field.ground_share(clouds[k], pose)
                             for k in ("base_link", "ground removed", "roi", "grid")},
                            int(np.isfinite(ranges).sum()), len(ranges)))
    print(f"{'all poses':14} {np.median(all_render):7.1f} {'':7} " + " ".join(f"{'':9}" for _ in stages)
          + f" {np.median(all_totals):7.1f} {np.median(all_cpu):6.1f}   (p95: total {np.percentile(all_totals, 95):.1f}, "
          f"cpu {np.percentile(all_cpu, 95):.1f} ms)")

    print("\npoints after each stage (last run per pose) and the share of ground hits among them")
    print(f"{'pose':14} {'pitch°':>6} {'roll°':>6} {'input':>7} {'ground−':>8} {'roi':>6} {'random':>7} {'grid':>5}"
          f"  {'ground%: in':>11} {'ground−':>7} {'roi':>5} {'grid':>5}  beams hit")
    for name, pose, n, share, hit, beams in counts_rows:
        roll, pitch, _ = rpy_from_quat(pose.rotation)
        print(f"{name:14} {math.degrees(pitch):6.1f} {math.degrees(roll):6.1f} {n['input']:7d} {n['ground removed']:8d} "
              f"{n['roi']:6d} {n['random']:7d} {n['grid']:5d}  {100 * share['base_link']:11.1f} "
              f"{100 * share['ground removed']:7.1f} {100 * share['roi']:5.1f} {100 * share['grid']:5.1f}  {hit}/{beams}")


if __name__ == "__main__":
    main()
