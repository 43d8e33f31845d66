"""A simulated RPLiDAR A1 (thesis §6.3.3): a planar scanner ray cast into the Martian world.

It depends on nothing of the simulator but TF and the clock: at each sample time it looks up the
rover's ground-truth pose (``world_frame`` → ``truth_frame``, which the simulator broadcasts), casts
its beams from ``lidar_link`` into the world's meshes (the ones the simulator collides with), adds
Gaussian noise and publishes a LaserScan. A real driver publishing the same scan in the same frame
replaces it without a change elsewhere.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from sojourn.core.plugin import Output
from sojourn.core.transforms import RigidTransform, quat_from_rpy
from sojourn.plugins.mars_world import DEFAULT_WORLD
from sojourn.plugins.mars_world.sensor import RayCastSensor, SensorFrames
from sojourn.schemas import Header, LaserScan


def cast_scan(scene, world_from_sensor: RigidTransform, bearings: np.ndarray) -> np.ndarray:
    """Distance along each beam (bearing about the sensor's z, in its x-y plane) to the first
    surface; inf where nothing is hit. ``scene`` is an open3d RaycastingScene."""
    import open3d as o3d

    directions = np.column_stack([np.cos(bearings), np.sin(bearings), np.zeros_like(bearings)])
    directions = world_from_sensor.apply(directions) - world_from_sensor.translation  # rotate only
    rays = np.hstack([np.broadcast_to(world_from_sensor.translation, directions.shape), directions])
    return scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy().astype(np.float64)


class Lidar(RayCastSensor):
    """Simulated RPLiDAR A1 in the mars_world meshes, following the rover's ground truth on TF."""

    class Params(SensorFrames):
        world: str = Field(str(DEFAULT_WORLD), description="world YAML file (the simulator's)")
        rate_hz: float = Field(10.0, gt=0, le=10, description="scans per second; the A1 spins at 5-10 Hz")
        samples: int = Field(1000, ge=2, le=100_000, description="beams over the field of view")
        fov_deg: float = Field(180.0, gt=0, le=360, description="field of view, centred on the x axis")
        range_min: float = Field(0.15, ge=0, description="m; nearer returns read -inf (REP-117)")
        range_max: float = Field(12.0, gt=0, description="m; farther or no return reads inf")
        noise_sigma: float = Field(0.01, ge=0, description="Gaussian range noise, m")
        seed: int = Field(0, description="noise seed: the same seed gives the same noise")
        mount_xyz: tuple[float, float, float] = Field((0.24, 0.0, 0.22), description="lidar_link in base_link, m "
                                                      "(on top of rover.urdf's sensor_mount)")
        mount_rpy: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="rad")
        frame_id: str = "lidar_link"

    outputs = {"scan": Output(LaserScan, block=True)}   # every sample counts: see RayCastSensor
    samples_are = "scans"

    def setup(self, scene) -> list[tuple[str, str, RigidTransform]]:
        p = self.params
        self.scene = scene
        self.rng = np.random.default_rng(p.seed)
        half = math.radians(p.fov_deg) / 2
        self.bearings = np.linspace(-half, half, p.samples, endpoint=p.fov_deg < 360)
        self.mount = RigidTransform(np.array(p.mount_xyz), quat_from_rpy(*p.mount_rpy))
        return [(p.base_frame, p.frame_id, self.mount)]

    def sample_at(self, stamp: int, base: RigidTransform) -> None:
        p = self.params
        ranges = cast_scan(self.scene, base @ self.mount, self.bearings)
        if p.noise_sigma:
            ranges += self.rng.normal(0.0, p.noise_sigma, ranges.shape)
        ranges[ranges > p.range_max] = np.inf
        ranges[ranges < p.range_min] = -np.inf
        self.publish("scan", LaserScan(
            header=Header(stamp=stamp, frame_id=p.frame_id), angle_min=float(self.bearings[0]),
            angle_max=float(self.bearings[-1]), angle_increment=float(self.bearings[1] - self.bearings[0]),
            scan_time=1.0 / p.rate_hz, range_min=p.range_min, range_max=p.range_max,
            ranges=ranges.astype(np.float32)))
