"""RGB-D point cloud → 2D scan (thesis §4.5–4.6): the depth camera's cloud, in base_link, with the
ground plane removed, cropped to a region of interest, down-sampled and projected to a LaserScan
that the SLAM takes as it takes the LiDAR's.

Each stage is one module with one config, applied in this order by ``PointCloudToScan.on_points``:

1. ``ground``: RANSAC plane fit, bounded inlier distance and normal-to-up angle (§4.5.1);
2. ``roi``: a box in base_link, by default Table 4.1's x 0–20, y ±20, z 0.05–0.5 m (§4.5.2);
3. ``downsample``: the mean per 5 cm grid cell (§4.5.3; the thesis first kept a random 5 %);
4. ``projection``: x–y only, the median range per bearing (§4.6; the thesis took the nearest).

Where this departs from the thesis it is measured (docs/results.md, "The depth cloud's scan"): a
random 5 % changes from frame to frame which points a beam sees, and the nearest of a beam's noisy
points lies in front of the surface by more the farther it is, so both made the RGB-D scans
disagree with each other; the thesis's stages stay one setting away (``downsample.random_fraction:
0.05``, ``scan.reduce: nearest``).

The scan is in ``base_frame`` (base_link) at the cloud's stamp: beam bearings are about base_link's
z axis from its origin, so a consumer needs no sensor frame of its own.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Input, Output, Plugin
from sojourn.core.tf_buffer import TransformError
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.pointcloud_to_scan.downsample import DownsampleConfig, downsample
from sojourn.plugins.pointcloud_to_scan.ground import GroundConfig, remove_ground
from sojourn.plugins.pointcloud_to_scan.projection import ScanConfig, project, to_scan
from sojourn.plugins.pointcloud_to_scan.roi import RoiConfig, crop
from sojourn.schemas import Header, LaserScan, PointCloud

__all__ = ["DownsampleConfig", "obstacle_points", "GroundConfig", "PointCloudToScan", "RoiConfig", "ScanConfig", "finite",
           "transform"]


def finite(points: np.ndarray) -> np.ndarray:
    """The points with three finite coordinates (a depth camera marks no return with NaN or inf)."""
    if np.isfinite(points).all():   # the usual case, ten times cheaper than the per-row test
        return points
    return points[np.isfinite(points).all(axis=1)]


def transform(points: np.ndarray, target_from_source: RigidTransform) -> np.ndarray:
    """Points (N×3 float32) from the source frame into the target frame, in float32."""
    m = target_from_source.as_matrix().astype(np.float32)
    return points @ m[:3, :3].T + m[:3, 3]


def thesis_stages(p: "PointCloudToScan.Params") -> "PointCloudToScan.Params":
    """``p`` with the thesis's down-sampling and projection: a random 5 % before the grid, the
    nearest point per beam (§4.5.3, §4.6)."""
    return p.model_copy(update={"downsample": p.downsample.model_copy(update={"random_fraction": 0.05}),
                                "scan": p.scan.model_copy(update={"reduce": "nearest"})})


def obstacle_points(points: np.ndarray, base_from_cloud: RigidTransform, p: "PointCloudToScan.Params",
                  ground_rng: np.random.Generator, sample_rng: np.random.Generator) -> np.ndarray:
    """The stages, top to bottom: the cloud (its own frame) → the obstacle points in base_frame
    (ground removed, inside the ROI, down-sampled). ``project`` and ``to_scan`` make the scan."""
    points = transform(finite(points), base_from_cloud)
    points, _ = remove_ground(points, p.ground, ground_rng)
    points = crop(points, p.roi)
    return downsample(points, p.downsample, sample_rng)


class PointCloudToScan(Plugin):
    """Depth camera point cloud → LaserScan in base_link: ground removal, ROI, down-sampling, projection."""

    class Params(BaseModel):
        ground: GroundConfig = Field(default_factory=GroundConfig, description="stage 1: ground-plane removal")
        roi: RoiConfig = Field(default_factory=RoiConfig, description="stage 2: region of interest in base_frame")
        downsample: DownsampleConfig = Field(default_factory=DownsampleConfig, description="stage 3: down-sampling")
        scan: ScanConfig = Field(default_factory=ScanConfig, description="stage 4: the LaserScan's beams")
        base_frame: str = Field("base_link", description="frame the stages work in and the scan is in")
        tf_timeout_s: float = Field(0.05, ge=0, description="wall time to wait for base_frame ← cloud frame "
                                    "at the cloud's stamp; then the cloud is dropped")
        publish_cloud: bool = Field(False, description="also publish the down-sampled cloud (base_frame) on "
                                    "`obstacles`, to look at in Foxglove")

    # The newest cloud is what matters: an older one waiting behind a slow frame is dropped.
    inputs = {"points": Input(PointCloud, queue=1)}
    outputs = {"rgbd_scan": Output(LaserScan), "obstacles": Output(PointCloud)}

    def on_start(self) -> None:
        p = self.params
        self.ground_rng = np.random.default_rng(p.ground.seed)
        self.sample_rng = np.random.default_rng(p.downsample.seed)
        self.dropped = 0
        _ = self.tf  # start listening now: the camera's static transforms arrive before its first cloud

    def on_points(self, msg: PointCloud) -> None:
        p = self.params
        base_from_cloud = self.lookup(msg.header)
        if base_from_cloud is None:
            return
        points = obstacle_points(msg.points, base_from_cloud, p, self.ground_rng, self.sample_rng)
        header = Header(stamp=msg.header.stamp, frame_id=p.base_frame)
        self.publish("rgbd_scan", to_scan(project(points, p.scan), p.scan, header))
        if p.publish_cloud and len(points):  # an empty cloud shows nothing
            self.publish("obstacles", PointCloud(header=header, points=points))

    def lookup(self, header: Header) -> RigidTransform | None:
        """base_frame ← the cloud's frame at its stamp, or None (logged, the cloud dropped)."""
        try:
            if not header.frame_id:
                raise TransformError("the cloud has no frame_id")
            return self.tf.lookup(self.params.base_frame, header.frame_id, header.stamp,
                                  timeout_s=self.params.tf_timeout_s)
        except (TransformError, ValueError) as e:
            self.dropped += 1
            if self.dropped == 1 or self.dropped % 100 == 0:
                self.log.warning("dropping a cloud (%d so far): no transform %s ← %r: %s", self.dropped,
                                 self.params.base_frame, header.frame_id, e)
            return None
