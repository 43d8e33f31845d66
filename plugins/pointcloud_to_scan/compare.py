"""How well a recording's ``rgbd_scan`` agrees with the LiDAR's ``scan`` (e.g. the output of
``launch/replay_rgbd_scan.yaml``): for each RGB-D scan, the LiDAR scan nearest in time, both in
base_link, and the distance from each RGB-D return to the nearest LiDAR return.

    python -m sojourn.plugins.pointcloud_to_scan.compare runs/demo/rgbd_scan.mcap [--namespace rover]

The two do not see the same things: the LiDAR's beams lie in one plane 0.29 m above the ground, the
RGB-D scan holds the nearest point 0.05–0.5 m above base_link, so a low rock is in the RGB-D scan
only, and a rock's outline differs between heights.
"""

from __future__ import annotations

import argparse

import numpy as np

from sojourn.core.recording import read_messages
from sojourn.plugins.lidar import Lidar


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording")
    ap.add_argument("--namespace", default="rover")
    a = ap.parse_args()
    rgbd_key, lidar_key = f"{a.namespace}/rgbd_scan", f"{a.namespace}/scan"
    rgbd, lidar = [], []
    for key, _, _, msg in read_messages(a.recording, [rgbd_key, lidar_key]):
        (rgbd if key == rgbd_key else lidar).append(msg)
    if not rgbd or not lidar:
        raise SystemExit(f"{a.recording}: needs both {rgbd_key} ({len(rgbd)}) and {lidar_key} ({len(lidar)})")
    # The LiDAR's mount is level (mount_rpy 0), so into base_link is a shift in x–y.
    shift = np.array(Lidar.Params().mount_xyz[:2])
    stamps = np.array([s.header.stamp for s in lidar])
    returns, gaps, dt = [], [], []
    for scan in rgbd:
        near = int(np.argmin(np.abs(stamps - scan.header.stamp)))
        dt.append(abs(stamps[near] - scan.header.stamp) / 1e6)
        p, q = scan.points(), lidar[near].points() + shift
        returns.append(len(p))
        if len(p) and len(q):
            gaps.append(np.sqrt(((p[:, None, :] - q[None, :, :]) ** 2).sum(-1)).min(axis=1))
    g = np.concatenate(gaps) if gaps else np.zeros(0)
    print(f"{len(rgbd)} rgbd scans, {len(lidar)} lidar scans; the nearest lidar scan in time is "
          f"{np.median(dt):.0f} ms away (median)")
    print(f"returns per rgbd scan: median {np.median(returns):.0f}, min {min(returns)}, max {max(returns)}")
    if len(g):
        print(f"distance from an rgbd return to the nearest lidar return: median {np.median(g):.3f} m; "
              f"{(g < 0.1).mean():.0%} within 0.1 m, {(g < 0.3).mean():.0%} within 0.3 m")


if __name__ == "__main__":
    main()
