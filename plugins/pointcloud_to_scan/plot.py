"""The pipeline's stages drawn, as the thesis's Figures 4.4–4.8 show them: one depth frame rendered
in the default rock field, in base_link, after each stage with its point count, and the resulting
scan over the LiDAR's at the same pose.

    python -m sojourn.plugins.pointcloud_to_scan.plot -o docs/images     # two PNGs, ~10 s

Writes ``pointcloud_to_scan_stages.png`` and ``pointcloud_to_scan_scan.png``. The 3D panels draw at
most ``--draw`` points each (every k-th); the titles give the real counts.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from sojourn.plugins.lidar import Lidar, cast_scan
from sojourn.plugins.pointcloud_to_scan import PointCloudToScan, finite, transform
from sojourn.plugins.pointcloud_to_scan.downsample import grid_average, random_sample
from sojourn.plugins.pointcloud_to_scan.ground import remove_ground
from sojourn.plugins.pointcloud_to_scan.projection import project
from sojourn.plugins.pointcloud_to_scan.rendered import RockField, track_poses
from sojourn.plugins.pointcloud_to_scan.roi import crop
from sojourn.core.transforms import RigidTransform, quat_from_rpy


def stage_clouds(points: np.ndarray, base_from_optical, p) -> list[tuple[str, np.ndarray]]:
    """The clouds after each stage, in the plugin's order, in base_link."""
    ground_rng, sample_rng = np.random.default_rng(p.ground.seed), np.random.default_rng(p.downsample.seed)
    base = transform(finite(points), base_from_optical)
    no_ground, _ = remove_ground(base, p.ground, ground_rng)
    roi = crop(no_ground, p.roi)
    random = random_sample(roi, p.downsample.random_fraction, sample_rng)
    grid = grid_average(random, p.downsample.grid_cell_m)
    return [("point cloud from the camera (Fig. 4.4)", base), ("ground plane removed (Fig. 4.6)", no_ground),
            ("inside the ROI (Fig. 4.7)", roi),
            (f"random {p.downsample.random_fraction:.0%}"
             + (" (every point; the thesis kept 5 %)" if p.downsample.random_fraction >= 1 else ""), random),
            (f"{p.downsample.grid_cell_m * 100:.0f} cm grid average (Fig. 4.8)", grid)]


def main() -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-o", "--out", default="docs/images", help="folder of the PNGs")
    ap.add_argument("--pose", type=int, default=1, help="which of the bench's six track poses")
    ap.add_argument("--draw", type=int, default=25_000, help="most points drawn per 3D panel")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    field = RockField()
    name, pose = track_poses(field.world, 6)[a.pose]
    p = PointCloudToScan.Params()
    clouds = stage_clouds(field.render(pose), field.renderer.base_from_optical, p)

    fig = plt.figure(figsize=(15, 9))
    lim = np.array([[0, 10], [-6, 6], [-0.4, 1.5]])
    for k, (title, cloud) in enumerate(clouds):
        ax = fig.add_subplot(2, 3, k + 1, projection="3d")
        shown = cloud[:: max(1, math.ceil(len(cloud) / a.draw))]
        ax.scatter(shown[:, 0], shown[:, 1], shown[:, 2], c=shown[:, 2], cmap="viridis", s=0.3 if len(shown) > 2000 else 3,
                   vmin=-0.2, vmax=0.8, linewidths=0)
        ax.set(xlim=lim[0], ylim=lim[1], zlim=lim[2], xlabel="x m", ylabel="y m", zlabel="z m",
               zticks=[0, 0.5, 1.0, 1.5])
        ax.set_box_aspect((lim[:, 1] - lim[:, 0]) * [1, 1, 2])   # heights drawn twice as tall
        ax.view_init(elev=25, azim=-150)
        ax.set_title(f"{title}\n{len(cloud):,} points", fontsize=10)
    ax = fig.add_subplot(2, 3, 6)
    counts = [len(c) for _, c in clouds]
    ax.bar(range(len(counts)), counts, color="tab:blue")
    ax.set_yscale("log")
    ax.set_xticks(range(len(counts)), ["camera", "ground\nremoved", "ROI", "random", "grid"])
    for i, n in enumerate(counts):
        ax.text(i, n * 1.1, f"{n:,}", ha="center", fontsize=9)
    ax.set_title("points after each stage (log scale)", fontsize=10)
    fig.suptitle(f"pointcloud_to_scan stages, one 640×360 depth frame in the rock field ({name}), base_link")
    fig.tight_layout()
    fig.savefig(out / "pointcloud_to_scan_stages.png", dpi=90)
    plt.close(fig)

    # The scan against the LiDAR's at the same pose (both in base_link).
    ranges = project(clouds[-1][1], p.scan)
    bearings = np.radians(p.scan.angle_min_deg + p.scan.angle_increment_deg * np.arange(len(ranges)))
    lp = Lidar.Params()
    mount = RigidTransform(np.array(lp.mount_xyz), quat_from_rpy(*lp.mount_rpy))
    half = math.radians(lp.fov_deg) / 2
    beams = np.linspace(-half, half, lp.samples)
    lidar_r = cast_scan(field.scene, pose @ mount, beams)
    lidar_ok = lidar_r <= lp.range_max
    lidar_xy = mount.apply(np.column_stack([lidar_r[lidar_ok] * np.cos(beams[lidar_ok]),
                                            lidar_r[lidar_ok] * np.sin(beams[lidar_ok]), np.zeros(lidar_ok.sum())]))
    hit = np.isfinite(ranges)
    fig, ax = plt.subplots(figsize=(8, 7))
    ax.scatter(lidar_xy[:, 1], lidar_xy[:, 0], s=2, c="0.6", label=f"LiDAR scan ({lidar_ok.sum()} returns, "
               f"{lp.mount_xyz[2] + 0.065:.2f} m above the ground)")
    ax.scatter(ranges[hit] * np.sin(bearings[hit]), ranges[hit] * np.cos(bearings[hit]), s=6, c="tab:red",
               label=f"rgbd_scan ({hit.sum()} of {len(ranges)} beams)")
    g = clouds[-1][1]
    ax.scatter(g[:, 1], g[:, 0], s=1, c="tab:blue", alpha=0.4, label=f"grid-averaged points ({len(g)})")
    for side in (-1, 1):
        a0 = math.radians(p.scan.angle_max_deg) * side
        ax.plot([0, 12 * math.sin(a0)], [0, 12 * math.cos(a0)], "k:", lw=0.8)
    ax.plot(0, 0, "k^", ms=8)
    ax.set(xlim=(8, -8), ylim=(-0.5, 12), xlabel="y m (left)", ylabel="x m (ahead)", aspect="equal",
           title=f"rgbd_scan vs the LiDAR at the same pose ({name}), base_link")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "pointcloud_to_scan_scan.png", dpi=90)
    plt.close(fig)
    for f in ("pointcloud_to_scan_stages.png", "pointcloud_to_scan_scan.png"):
        print(out / f)


if __name__ == "__main__":
    main()
