"""A stand-in sensor for examples and tests: a laser scanner driven round a room."""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Output, Plugin
from sojourn.core.tf import to_msg
from sojourn.core.transforms import RigidTransform
from sojourn.schemas import Header, LaserScan, Odometry, Pose, Quaternion, Vector3
from sojourn.schemas.nav import PoseWithCovariance


class SyntheticScan(Plugin):
    """Simulated 2D laser in a box room with a pillar, on a robot driving a circle (scan, odom, TF)."""

    class Params(BaseModel):
        rate_hz: float = Field(10.0, gt=0, le=1000, description="scans per second")
        beams: int = Field(360, ge=2, le=100_000, description="beams over the field of view")
        fov_deg: float = Field(360.0, gt=0, le=360, description="field of view, centred ahead")
        range_max: float = Field(12.0, gt=0, description="metres; farther walls give no return")
        room: tuple[float, float] = Field((10.0, 6.0), description="room size x, y in metres, centred on odom")
        pillar: tuple[float, float, float] = Field((2.0, 1.0, 0.4), description="pillar centre x, y and radius")
        path_radius: float = Field(1.5, gt=0, description="radius of the circle the robot drives")
        speed: float = Field(0.5, ge=0, description="m/s along the circle")
        noise_sigma: float = Field(0.01, ge=0, description="Gaussian range noise, metres")
        seed: int = Field(0, description="noise seed: the same seed gives the same scans")
        odom_frame: str = "odom"
        base_frame: str = "base_link"
        laser_frame: str = "laser"
        laser_offset: tuple[float, float, float] = Field((0.2, 0.0, 0.3), description="laser in base_link")

    outputs = {"scan": Output(LaserScan), "odom": Output(Odometry)}

    def on_start(self) -> None:
        p = self.params
        self.rng = np.random.default_rng(p.seed)
        self.t0 = self.now()
        half = math.radians(p.fov_deg) / 2
        self.angles = np.linspace(-half, half, p.beams, endpoint=p.fov_deg < 360)
        self.laser_in_base = RigidTransform(np.array(p.laser_offset), np.array([0, 0, 0, 1.0]))
        self.send_transforms([to_msg(p.base_frame, p.laser_frame, self.t0, self.laser_in_base)], static=True)
        self.every(1.0 / p.rate_hz, self.tick)

    def pose_at(self, t_s: float) -> tuple[float, float, float]:
        p = self.params
        phi = p.speed * t_s / p.path_radius
        return p.path_radius * math.cos(phi), p.path_radius * math.sin(phi), phi + math.pi / 2

    def tick(self) -> None:
        p, stamp = self.params, self.now()
        x, y, yaw = self.pose_at((stamp - self.t0) / 1e9)
        base = RigidTransform.from_xyz_yaw(x, y, 0.0, yaw)
        laser = base @ self.laser_in_base
        ranges = self.cast(laser.translation[:2], laser.yaw + self.angles)
        ranges += self.rng.normal(0.0, p.noise_sigma, ranges.shape) if p.noise_sigma else 0.0
        ranges[ranges > p.range_max] = np.inf
        self.send_transforms([to_msg(p.odom_frame, p.base_frame, stamp, base)])
        self.publish("scan", LaserScan(
            header=Header(stamp=stamp, frame_id=p.laser_frame), angle_min=float(self.angles[0]),
            angle_max=float(self.angles[-1]), angle_increment=float(self.angles[1] - self.angles[0]),
            scan_time=1.0 / p.rate_hz, range_min=0.05, range_max=p.range_max, ranges=ranges.astype(np.float32)))
        self.publish("odom", Odometry(
            header=Header(stamp=stamp, frame_id=p.odom_frame), child_frame_id=p.base_frame,
            pose=PoseWithCovariance(pose=Pose(position=Vector3(x=x, y=y), orientation=Quaternion.from_yaw(yaw)))))

    def cast(self, origin: np.ndarray, bearings: np.ndarray) -> np.ndarray:
        """Distance along each bearing to the first wall or the pillar (exact 2D ray casting)."""
        p = self.params
        d = np.column_stack([np.cos(bearings), np.sin(bearings)])
        half = np.array(p.room) / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            # Inside an axis-aligned box, the exit distance is the nearest positive slab crossing.
            t_walls = np.where(d > 0, (half - origin) / d, (-half - origin) / d)
        t = np.nanmin(np.where(t_walls > 0, t_walls, np.inf), axis=1)
        c, r = np.array(p.pillar[:2]) - origin, p.pillar[2]
        along = d @ c
        disc = along**2 - (c @ c - r * r)
        hit = (disc >= 0) & (along > 0)
        t_pillar = np.where(hit, along - np.sqrt(np.where(hit, disc, 0)), np.inf)
        return np.minimum(t, np.where(t_pillar > 0, t_pillar, np.inf))
