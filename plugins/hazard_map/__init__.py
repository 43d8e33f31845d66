"""Hazard map: a rolling traversability cost map in ``map`` from the depth camera's points and the
LiDAR's scan, placed by the rover's estimated pose (``map → base_link`` on TF: the SLAM's), never by
the ground truth.

Each depth frame goes through ``terrain`` (height above the local ground plane, step between
neighbours, slope and roughness over the footprint, all within the frame) into ``grid`` (the
nearest view of each cell wins; the LiDAR's hits and free beams as evidence), which makes the costs
(``navigation.costmap``: lethal, inscribed, inflated, soft). Published on ``costmap`` as an
OccupancyGrid (Foxglove shows a Grid) at ``publish_hz`` of the run's clock, and the raw layers on
``layers`` (HazardLayers) every ``layers_every`` maps.

When the SLAM's estimate jumps (a loop closure moves the trajectory it publishes on ``slam_path``:
its newest pose known before moves by more than ``jump_m`` / ``jump_deg``), what has been seen is
moved with it (``HazardGrid.reanchor``). The steady corrections of map → odom are not jumps: they
say the odometry drifted, not that the map moved.
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Input, Output, Plugin
from sojourn.core.tf_buffer import TransformError
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.hazard_map.grid import CostConfig, HazardGrid
from sojourn.plugins.hazard_map.terrain import TerrainConfig, analyse, bin_points
from sojourn.plugins.navigation import HazardLayers
from sojourn.plugins.navigation.costmap import GridGeometry, to_occupancy
from sojourn.plugins.navigation.pose import EstimatedPose
from sojourn.schemas import Header, LaserScan, OccupancyGrid, Path, PointCloud

__all__ = ["CostConfig", "HazardGrid", "HazardMap", "TerrainConfig"]


class HazardMap(Plugin):
    """Traversability cost map (rocks, steps, slopes, inflated by the footprint) from depth points and scans."""

    class Params(BaseModel):
        size_m: float = Field(60.0, gt=0, description="side of the square window kept round the rover, m")
        resolution: float = Field(0.1, gt=0, description="cell size, m")
        map_frame: str = Field("map", description="the frame of the map (the SLAM's)")
        base_frame: str = "base_link"
        publish_hz: float = Field(2.0, gt=0, description="cost maps per second of the run's clock")
        layers_every: int = Field(10, ge=0, description="publish the raw layers with every n-th map (0: never): "
                                  "four float32 grids, 5.8 MB a message at the default size")
        depth_range_m: float = Field(8.0, gt=0, description="points further from the camera are not used")
        lidar_range_m: float = Field(10.0, gt=0, description="LiDAR returns further than this are not used")
        lidar_clear_m: float = Field(0.2, ge=0, description="a beam clears the cells up to this short of its return")
        terrain: TerrainConfig = Field(default_factory=TerrainConfig)
        costs: CostConfig = Field(default_factory=CostConfig)
        jump_m: float = Field(0.05, gt=0, description="the SLAM's trajectory moving more than this at its newest "
                              "common pose between two publications is a jump (a loop closure): re-anchor")
        jump_deg: float = Field(0.5, gt=0, description="... or turning more than this")
        tf_timeout_s: float = Field(0.0, ge=0, description="wall time to wait for the SLAM's correction at an "
                                    "input's stamp (then its latest is used with the odometry of the stamp)")

    inputs = {"points": Input(PointCloud, queue=2, queue_bytes=16 << 20), "scan": Input(LaserScan, queue=5),
              "slam_path": Input(Path, key="slam/path", queue=1)}
    outputs = {"costmap": Output(OccupancyGrid), "layers": Output(HazardLayers)}

    def on_start(self) -> None:
        p = self.params
        self.pose = EstimatedPose(self.tf, p.map_frame, p.base_frame, p.tf_timeout_s)
        self.grid: HazardGrid | None = None          # made at the first pose
        self.trajectory: dict[int, RigidTransform] = {}   # the SLAM's last published poses, by stamp
        self.maps = self.frames = self.scans = self.jumps = 0
        self.frame_ms = 0.0
        self.warned: set[str] = set()
        self.every(1.0 / p.publish_hz, self.publish_map)
        self.log.info("hazard map: %.0f m at %.2f m, lethal above %.2f m height / %.2f m step / %.0f° slope, "
                      "robot radius %.2f m, inflation %.2f m", p.size_m, p.resolution, p.costs.max_height_m,
                      p.costs.max_step_m, p.costs.max_slope_deg, p.costs.robot_radius_m, p.costs.inflation_radius_m)

    # -- placing an input -------------------------------------------------------------------------
    def _place(self, header: Header) -> RigidTransform | None:
        """map ← the input's frame at its stamp, after following the rover and any jump."""
        p = self.params
        try:
            sensor = self.pose.at(header.stamp, header.frame_id)
            base = self.pose.at(header.stamp)
        except TransformError as e:
            self._warn_once("pose", "no pose in %s yet (waiting for the SLAM and the odometry): %s", p.map_frame, e)
            return None
        x, y = base.translation[:2]
        if self.grid is None:
            self.grid = HazardGrid(GridGeometry.centred(x, y, p.size_m, p.resolution), p.costs)
        else:
            self.grid.follow(x, y)
        return sensor

    def on_slam_path(self, msg: Path) -> None:
        p = self.params
        poses = {ps.header.stamp: RigidTransform.from_pose2d(ps.pose.position.x, ps.pose.position.y,
                                                             ps.pose.orientation.yaw()) for ps in msg.poses[-50:]}
        common = sorted(set(poses) & set(self.trajectory))
        old, self.trajectory = self.trajectory, poses
        if not common or self.grid is None:
            return
        stamp = common[-1]
        jump = poses[stamp] @ old[stamp].inverse()          # new map ← old map
        moved = float(np.hypot(*jump.translation[:2]))
        turned = abs(math.degrees(jump.yaw))
        if moved > p.jump_m or turned > p.jump_deg:
            self.grid.reanchor(jump)
            self.jumps += 1
            self.log.info("the SLAM's estimate jumped %.2f m, %.1f° (a loop closure): map re-anchored (%d so far)",
                          moved, turned, self.jumps)

    def on_points(self, msg: PointCloud) -> None:
        t = time.perf_counter()
        sensor = self._place(msg.header)
        if sensor is None or len(msg.points) == 0:
            return
        p = self.params
        points = sensor.apply(msg.points.astype(np.float64))
        cells = bin_points(points, tuple(sensor.translation[:2]), self.grid.geometry, p.depth_range_m,
                           p.terrain.min_points)
        if cells is not None:
            self.grid.insert_terrain(analyse(cells, self.grid.geometry, p.terrain))
        self.frames += 1
        self.frame_ms += (time.perf_counter() - t) * 1e3

    def on_scan(self, msg: LaserScan) -> None:
        sensor = self._place(msg.header)
        if sensor is None:
            return
        p = self.params
        r = msg.ranges.astype(np.float64)
        b = msg.bearings()
        hit = np.isfinite(r) & (r >= msg.range_min) & (r <= min(msg.range_max, p.lidar_range_m))
        # A beam without a return saw nothing up to its range limit; one with a return, nothing short of it.
        free = np.where(hit, r - p.lidar_clear_m, np.where(np.isposinf(r), min(msg.range_max, p.lidar_range_m), 0.0))
        origin = sensor.translation[:2]
        directions = sensor.apply(np.column_stack([np.cos(b), np.sin(b), np.zeros_like(b)]))[:, :2] - origin
        ends = origin + directions * np.maximum(free, 0.0)[:, None]
        hits = origin + directions[hit] * r[hit][:, None]
        self.grid.insert_scan(origin, hits, ends[free > 0])
        self.scans += 1

    def _warn_once(self, key: str, fmt: str, *args) -> None:
        if key not in self.warned:
            self.warned.add(key)
            self.log.warning(fmt, *args)

    # -- output -----------------------------------------------------------------------------------
    def publish_map(self) -> None:
        if self.grid is None:
            return
        p = self.params
        header = Header(stamp=self.now(), frame_id=p.map_frame)
        self.publish("costmap", to_occupancy(self.grid.costs(), self.grid.geometry, header))
        self.maps += 1
        if p.layers_every and self.maps % p.layers_every == 1 % p.layers_every:
            layers = self.grid.layer_arrays()
            self.publish("layers", HazardLayers(header=header, info=self.grid.geometry.info(), **layers))
        if self.maps == 1 or self.maps % 60 == 0:
            self.log.info("map %d: %d depth frames (%.0f ms each), %d scans, %d re-anchorings", self.maps,
                          self.frames, self.frame_ms / max(self.frames, 1), self.scans, self.jumps)
