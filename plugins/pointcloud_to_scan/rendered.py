"""Real depth clouds for the benchmark and the pictures: the depth camera's renderer (its default
640×360 D435 params) in the default rock field, at poses along the figure-eight, with the rover
sitting on the terrain (its pitch and roll follow the relief under its wheels)."""

from __future__ import annotations

import math

import numpy as np

from sojourn.core.transforms import RigidTransform, quat_from_rpy
from sojourn.plugins.depth_camera import DepthCamera, DepthRenderer
from sojourn.plugins.mars_world import DEFAULT_WORLD, build_meshes, height_at, load_world, raycasting_scene
from sojourn.plugins.mars_world.world import Figure8, WorldConfig

WHEEL_RADIUS, WHEELBASE, TRACK = 0.065, 0.42, 0.36   # rover.urdf: base_link is at the wheel centres


def rover_on_terrain(world: WorldConfig, x: float, y: float, yaw: float) -> RigidTransform:
    """base_link at (x, y) heading ``yaw``, pitched and rolled by the ground under its wheels."""
    c, s = math.cos(yaw), math.sin(yaw)

    def h(forward: float, left: float) -> float:
        return float(height_at(world, x + c * forward - s * left, y + s * forward + c * left))
    pitch = math.atan2(h(-WHEELBASE / 2, 0) - h(WHEELBASE / 2, 0), WHEELBASE)  # nose down is positive
    roll = math.atan2(h(0, TRACK / 2) - h(0, -TRACK / 2), TRACK)              # left side up is positive
    z = (h(WHEELBASE / 2, 0) + h(-WHEELBASE / 2, 0)) / 2 + WHEEL_RADIUS
    return RigidTransform(np.array([x, y, z]), quat_from_rpy(roll, pitch, yaw))


def track_poses(world: WorldConfig, count: int, start_m: float = 1.0) -> list[tuple[str, RigidTransform]]:
    """``count`` poses spread along the default figure-eight, named by the distance along it."""
    step = 0.05
    line = Figure8(shape="figure8").centerline(step_m=step)
    out = []
    for i in (np.linspace(0, len(line) - 2, count, endpoint=False) + start_m / step).astype(int) % (len(line) - 1):
        (x, y), (x1, y1) = line[i], line[i + 1]
        out.append((f"track {i * step:4.1f} m", rover_on_terrain(world, x, y, math.atan2(y1 - y, x1 - x))))
    return out


class RockField:
    """The default world's meshes in an open3d scene, and the depth camera rendering in it."""

    def __init__(self, camera: DepthCamera.Params | None = None):
        self.world = load_world(DEFAULT_WORLD)
        self.scene = raycasting_scene(build_meshes(self.world))
        self.camera = camera or DepthCamera.Params()
        self.renderer = DepthRenderer(self.scene, self.camera)

    def render(self, world_from_base: RigidTransform) -> np.ndarray:
        """The depth camera's points (N×3 float32, optical frame) at a base_link pose."""
        return self.renderer.render(world_from_base)[1]

    def ground_share(self, cloud: np.ndarray, world_from_base: RigidTransform) -> float:
        """Share of ``cloud``'s points (base_link) whose nearest surface in the world is the ground
        (mesh 0): a label that holds for grid means as well as for subsets of the rendered points."""
        import open3d as o3d
        if len(cloud) == 0:
            return 0.0
        query = o3d.core.Tensor(world_from_base.apply(cloud).astype(np.float32))
        return float((self.scene.compute_closest_points(query)["geometry_ids"].numpy() == 0).mean())
