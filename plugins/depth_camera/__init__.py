"""A simulated RealSense D435 (thesis §6.3.5): a pinhole depth camera ray cast into the Martian world.

Like the lidar it depends on nothing of the simulator but TF and the clock: at each sample time it
looks up the rover's ground-truth pose (``world_frame`` → ``truth_frame``), casts one ray per pixel
from ``depth_camera_optical_frame`` into the world's meshes, adds depth noise that grows with the
square of the distance (as a stereo depth camera's does), drops what is outside 0.105–10 m and
publishes the points in the optical frame (REP-103: z forward, x right, y down), and optionally
the depth image (32FC1, metres; -inf too near, +inf too far or no return, as REP-118) with its
CameraInfo.

Frames (static, REP-105): ``base_link`` → ``depth_camera_link`` (x forward, z up; at the front of
the rover, pitched down by ``tilt_deg``) → ``depth_camera_optical_frame``.

The pinhole helpers here (``intrinsics``, ``pixel_rays``, ``cast_pinhole``, ``camera_info``,
``OPTICAL_FROM_LINK``) are shared with the stereo camera.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, model_validator

from sojourn.core.plugin import Output
from sojourn.core.transforms import RigidTransform, quat_from_rpy
from sojourn.plugins.mars_world import DEFAULT_WORLD
from sojourn.plugins.mars_world.sensor import RayCastSensor, SensorFrames
from sojourn.schemas import CameraInfo, Header, Image, PointCloud

#: A camera link (x forward, y left, z up) to its optical frame (z forward, x right, y down).
OPTICAL_FROM_LINK = RigidTransform(np.zeros(3), quat_from_rpy(-math.pi / 2, 0.0, -math.pi / 2))


def intrinsics(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """The 3×3 K of an undistorted pinhole with square pixels and the principal point at the
    image centre. Pixel (u, v) has its centre at (u, v) (the ROS/OpenCV convention), so the
    image spans u ∈ [-0.5, width - 0.5] and the horizontal field of view is exactly ``hfov_deg``."""
    fx = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    return np.array([[fx, 0.0, (width - 1) / 2], [0.0, fx, (height - 1) / 2], [0.0, 0.0, 1.0]])


def pixel_rays(k: np.ndarray, width: int, height: int) -> np.ndarray:
    """(height, width, 3) ray directions in the optical frame, scaled to z = 1: the ray through
    pixel (u, v) is ((u - cx) / fx, (v - cy) / fy, 1), so a hit's ray parameter is its depth."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    return np.dstack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)])


def cast_pinhole(scene, world_from_optical: RigidTransform, rays: np.ndarray,
                 surface: bool = True) -> dict[str, np.ndarray]:
    """Cast ``rays`` (from ``pixel_rays``) from an optical frame into an open3d RaycastingScene.
    Returns float32 ``depth`` (H×W, the optical z of the first hit, m; inf where nothing is hit),
    ``points`` (H×W×3 hit points in the world frame), ``normals`` (H×W×3, the hit triangle's unit normal in
    the world, turned to face the camera) and ``ids`` (H×W, index of the mesh hit; -1 for none);
    with ``surface=False`` only ``depth``, which is cheaper."""
    import open3d as o3d

    h, w, _ = rays.shape
    r = world_from_optical.as_matrix()[:3, :3].astype(np.float32)
    packed = np.empty((h * w, 6), dtype=np.float32)
    packed[:, :3] = world_from_optical.translation
    np.matmul(rays.reshape(-1, 3).astype(np.float32, copy=False), r.T, out=packed[:, 3:])  # rotate only
    out = scene.cast_rays(o3d.core.Tensor.from_numpy(packed))
    t = out["t_hit"].numpy()
    if not surface:
        return {"depth": t.reshape(h, w)}
    hit = np.isfinite(t)
    dirs = packed[:, 3:]
    normals = out["primitive_normals"].numpy()
    normals *= np.where(np.einsum("ij,ij->i", normals, dirs) > 0, np.float32(-1), np.float32(1))[:, None]
    ids = out["geometry_ids"].numpy().astype(np.int64)
    ids[~hit] = -1
    points = packed[:, :3] + dirs * np.where(hit, t, np.float32(0))[:, None]
    return {"depth": t.reshape(h, w), "points": points.reshape(h, w, 3),
            "normals": normals.reshape(h, w, 3), "ids": ids.reshape(h, w)}


def camera_info(header: Header, k: np.ndarray, width: int, height: int, tx: float = 0.0) -> CameraInfo:
    """CameraInfo of an undistorted pinhole; ``tx`` is p[0, 3] (−fx · baseline for a right camera)."""
    p = np.hstack([k, np.zeros((3, 1))])
    p[0, 3] = tx
    return CameraInfo(header=header, height=height, width=width, d=np.zeros(5), k=k, p=p)


def mount_transform(xyz, tilt_deg: float, yaw_deg: float = 0.0) -> RigidTransform:
    """A camera link in base_link: at ``xyz``, pitched down by ``tilt_deg`` (positive pitch about
    y turns x towards −z), yawed by ``yaw_deg``."""
    return RigidTransform(np.array(xyz, dtype=np.float64),
                          quat_from_rpy(0.0, math.radians(tilt_deg), math.radians(yaw_deg)))


def add_depth_noise(depth: np.ndarray, k: float, rng: np.random.Generator) -> np.ndarray:
    """Depth with Gaussian noise of σ = k · z² (the stereo-matching error of a D435 grows with the
    square of the distance); inf stays inf."""
    if not k:
        return depth.copy()
    z = np.where(np.isfinite(depth), depth, 0).astype(np.float32)
    noise = rng.standard_normal(depth.shape, dtype=np.float32)
    return np.where(np.isfinite(depth), z + noise * (np.float32(k) * z * z), depth)


class DepthRenderer:
    """The depth camera without the process: a scene, the camera's params (``DepthCamera.Params``)
    and its noise generator; ``render`` makes one frame from a base_link pose in the world."""

    def __init__(self, scene, params: "DepthCamera.Params"):
        p = self.params = params
        self.scene = scene
        self.rng = np.random.default_rng(p.seed)
        self.k = intrinsics(p.width, p.height, p.hfov_deg)
        self.rays = pixel_rays(self.k, p.width, p.height).astype(np.float32)
        self.mount = mount_transform(p.mount_xyz, p.tilt_deg)
        self.base_from_optical = self.mount @ OPTICAL_FROM_LINK

    def render(self, world_from_base: RigidTransform) -> tuple[np.ndarray, np.ndarray]:
        """The noisy depth image (H×W float32, m; as REP-118, -inf nearer than range_min, +inf
        beyond range_max or where nothing is hit) and the points within range in the optical
        frame (N×3 float32, in row-major pixel order)."""
        p = self.params
        depth = add_depth_noise(cast_pinhole(self.scene, world_from_base @ self.base_from_optical,
                                             self.rays, surface=False)["depth"], p.noise_k, self.rng)
        near, far = depth < p.range_min, ~(depth <= p.range_max)  # far: no hit (inf) as well
        ok = ~(near | far)
        points = self.rays[ok] * depth[ok][:, None]
        image = depth.astype(np.float32, copy=True)
        image[near], image[far] = -np.inf, np.inf
        return image, points


class DepthCamera(RayCastSensor):
    """Simulated RealSense D435 depth camera in the mars_world meshes, following the rover's ground
    truth on TF; publishes a PointCloud in its optical frame (and the depth image, optionally)."""

    class Params(SensorFrames):
        world: str = Field(str(DEFAULT_WORLD), description="world YAML file (the simulator's)")
        rate_hz: float = Field(5.0, gt=0, le=90, description="frames per second")
        width: int = Field(640, ge=2, le=1280, description="pixels; the D435 has 1280×720 at most")
        height: int = Field(360, ge=2, le=720, description="pixels")
        hfov_deg: float = Field(86.0, gt=0, lt=180, description="horizontal field of view (D435: 86°)")
        range_min: float = Field(0.105, ge=0, description="m; nearer returns are dropped")
        range_max: float = Field(10.0, gt=0, description="m; farther returns are dropped")
        noise_k: float = Field(0.0025, ge=0, description="depth noise σ = noise_k · z², 1/m "
                               "(0.0025 gives 1 cm at 2 m and 25 cm at 10 m)")
        seed: int = Field(0, description="noise seed: the same seed gives the same noise")
        mount_xyz: tuple[float, float, float] = Field((0.26, 0.0, 0.18),
                                                      description="depth_camera_link in base_link, m")
        tilt_deg: float = Field(10.0, ge=-90, le=90, description="pitch down of the camera, degrees")
        publish_depth: bool = Field(True, description="also publish the depth image and camera_info")
        link_frame: str = "depth_camera_link"
        frame_id: str = Field("depth_camera_optical_frame", description="frame of points and images")

        @model_validator(mode="after")
        def _range(self) -> "DepthCamera.Params":
            if self.range_min >= self.range_max:
                raise ValueError(f"range_min {self.range_min} is not below range_max {self.range_max}")
            return self

    # Every sample counts (see RayCastSensor): block rather than drop on a congested link.
    outputs = {"points": Output(PointCloud, block=True), "depth": Output(Image, block=True),
               "camera_info": Output(CameraInfo, block=True)}

    samples_are = "frames"

    def setup(self, scene) -> list[tuple[str, str, RigidTransform]]:
        p = self.params
        self.renderer = DepthRenderer(scene, p)
        return [(p.base_frame, p.link_frame, self.renderer.mount), (p.link_frame, p.frame_id, OPTICAL_FROM_LINK)]

    def sample_at(self, stamp: int, base: RigidTransform) -> None:
        p = self.params
        depth, points = self.renderer.render(base)
        header = Header(stamp=stamp, frame_id=p.frame_id)
        self.publish("points", PointCloud(header=header, points=points))
        if p.publish_depth:
            self.publish("depth", Image.from_array(depth, "32FC1", header))
            self.publish("camera_info", camera_info(header, self.renderer.k, p.width, p.height))
