"""How well a recording's ``rgbd_scan`` agrees with the LiDAR's ``scan`` (e.g. the output of
``launch/replay_rgbd_scan.yaml``): for each RGB-D scan, the LiDAR scan nearest in time, both in
base_link, and the distance from each RGB-D return to the nearest LiDAR return.

    python -m sojourn.plugins.pointcloud_to_scan.compare runs/demo/rgbd_scan.mcap [--namespace rover]
    python -m sojourn.plugins.pointcloud_to_scan.compare runs/demo/mission.mcap --fit

``--fit`` (a recording with the ground truth) asks what the SLAM would see: where each RGB-D scan
fits best (the local matcher's correlative search around its true pose) in a map of every LiDAR
scan laid at its true pose, and in a map of the RGB-D scan before it at its true pose; the offsets
are in the rover's frame (forward, left, turn).

The two do not see the same things: the LiDAR's beams lie in one plane 0.29 m above the ground, the
RGB-D scan holds the nearest point 0.05–0.5 m above base_link, so a low rock is in the RGB-D scan
only, and a rock's outline differs between heights.
"""

from __future__ import annotations

import argparse

import numpy as np

from sojourn.core.recording import read_messages
from sojourn.plugins.lidar import Lidar


def fit(recording: str, namespace: str, every: int = 10) -> dict[str, np.ndarray]:
    """Best-fit offsets (forward, left m; turn rad) of every ``every``-th RGB-D scan: against the
    LiDAR map (``"lidar_map"``) and against the previous RGB-D scan (``"previous_rgbd"``)."""
    from sojourn.plugins.evaluator.experiments import derive
    from sojourn.plugins.slam.grid import ProbabilityGrid
    from sojourn.plugins.slam.matching import LocalMatchConfig, correlative_search
    from sojourn.plugins.slam.pose_graph import between
    from sojourn.plugins.slam.scan import voxel_filter
    from sojourn.plugins.slam.submaps import Submap

    streams = derive(recording, namespace=namespace)
    if not streams.scans.get("lidar") or not streams.scans.get("rgbd"):
        raise SystemExit(f"{recording}: --fit needs LiDAR and RGB-D scans (found: {sorted(streams.scans)})")
    truth = streams.truth
    yaw = np.unwrap(truth.yaw)

    def pose(stamp: int) -> np.ndarray:
        x, y = (np.interp(stamp, truth.stamps, truth.positions[:, i]) for i in (0, 1))
        return np.array([x, y, np.interp(stamp, truth.stamps, yaw)])

    def submap(scans) -> Submap:   # the scans laid at their true poses
        built = Submap(0, 0, np.zeros(3), ProbabilityGrid())
        for stamp, scan in scans:
            built.insert(0, pose(stamp), scan.hits, scan.misses, scan.origin)
        return built

    def offset(built: Submap, stamp, scan) -> np.ndarray:
        prior = pose(stamp)
        best, _ = correlative_search(built.field(1.0), voxel_filter(scan.hits, 0.05), prior, search)
        return between(prior, best)

    # A wide window; a faint pull to the true pose only breaks ties (a scan sliding along a wall).
    search = LocalMatchConfig(linear_window=0.4, angular_window=np.radians(3), prior_distance_weight=0.01)
    inside = [(t, s) for t, s in streams.scans["rgbd"] if truth.stamps[0] <= t <= truth.stamps[-1]]
    lidar_map = submap((t, s) for t, s in streams.scans["lidar"] if truth.stamps[0] <= t <= truth.stamps[-1])
    out = {"lidar_map": [], "previous_rgbd": []}
    for k in range(1, len(inside), every):
        out["lidar_map"].append(offset(lidar_map, *inside[k]))
        out["previous_rgbd"].append(offset(submap([inside[k - 1]]), *inside[k]))
    return {k: np.array(v) for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording")
    ap.add_argument("--namespace", default="rover")
    ap.add_argument("--fit", action="store_true", help="best-fit offsets against a LiDAR map (needs the ground truth)")
    a = ap.parse_args()
    if a.fit:
        for name, v in fit(a.recording, a.namespace).items():
            q = np.percentile(v, [25, 50, 75], axis=0)
            print(f"{len(v)} RGB-D scans against the {name.replace('_', ' ')}: best fit forward "
                  f"{q[1, 0]:+.3f} m ({q[0, 0]:+.3f}…{q[2, 0]:+.3f}), left {q[1, 1]:+.3f} m, "
                  f"turn {np.degrees(q[1, 2]):+.2f}° (median, quartiles)")
        return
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
