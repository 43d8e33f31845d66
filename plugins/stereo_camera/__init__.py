"""A simulated RealSense T265-like stereo pair (thesis §6.3.4): two grey pinhole cameras 64 mm
apart, rendered by ray casting into the Martian world.

Each pixel's ray is cast into the world's meshes (the ones the simulator collides with, through
``sojourn.plugins.depth_camera.cast_pinhole``). What the pixel receives is the hit's albedo — a
world-fixed procedural texture (a few octaves of value noise on the hit point's world
coordinates, so features stay put on the ground and rocks and can be tracked from frame to frame
and from one eye to the other), faint on the world's patches of sand — times the light there: the
sun's (Lambertian, with the hit triangle's normal), unless a rock or the rover itself stands
between the point and the sun (a shadow ray per pixel), and the dusty sky's (isotropic, as much
as the point's normal sees of the sky). The sun moves over the run (the world's ``light``,
``mars_world/sun.py``); what no ray hits is the sky. The sensor then does what a camera's does:
auto-exposure (the pair shares one gain, steered towards a target mean grey a little each
frame), shot noise from a full well of electrons, read noise, clipping at 255, and mono8
quantisation (``exposure.py``). The images are undistorted pinhole (the thesis ignores the
T265's fisheye distortion too), with a narrower default field of view than its 163°.

Frames (static, REP-105): ``base_link`` → ``stereo_camera_link`` (x forward, z up, centred
between the eyes, pitched down by ``tilt_deg``) → ``stereo_left_link`` / ``stereo_right_link``
(± baseline / 2 along y) → ``stereo_left_optical_frame`` / ``stereo_right_optical_frame``
(z forward, x right, y down). The right CameraInfo has p[0, 3] = −fx · baseline, as ROS's.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

import numpy as np
from numba import njit
from pydantic import Field

from sojourn.core.plugin import Output
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.depth_camera import (
    OPTICAL_FROM_LINK, camera_info, cast_pinhole, intrinsics, mount_transform, pixel_rays,
)
from sojourn.plugins.mars_world import DEFAULT_WORLD, sun
from sojourn.plugins.mars_world.sensor import RayCastSensor, SensorFrames
from sojourn.plugins.mars_world.world import Light, Surface, WorldConfig, load_world
from sojourn.plugins.stereo_camera.exposure import AutoExposure, Exposure
from sojourn.schemas import CameraInfo, Header, Image

#: Value-noise octaves of the albedo: (cell size in m, weight). From rock-sized blotches down to
#: centimetre grain, so that there is texture to track at every distance the camera sees.
OCTAVES = ((1.5, 0.25), (0.45, 0.2), (0.15, 0.2), (0.05, 0.2), (0.016, 0.15))


_PRIMES = (np.uint64(0x9E3779B185EBCA87), np.uint64(0xC2B2AE3D27D4EB4F), np.uint64(0x165667B19E3779F9))


def _salt(seed: int) -> np.uint64:
    return np.uint64((seed * 0x27D4EB2F165667C5 + 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF)


@njit(cache=True, inline="always")
def _axis(x, cell, prime):
    """One axis of a lattice cell: smoothstep weight and the lower and upper corners' hash shares."""
    q = x / cell
    i = np.floor(q)
    f = np.float32(q - i)
    u = np.uint64(np.int64(i))
    return f * f * (np.float32(3.0) - np.float32(2.0) * f), u * prime, (u + np.uint64(1)) * prime


@njit(cache=True, inline="always")
def _mix01(h):
    """A uniform value in [0, 1) from a combined lattice hash (a splitmix64-like finaliser)."""
    h = h ^ (h >> np.uint64(31))
    h = h * np.uint64(0xBF58476D1CE4E5B9)
    h = h ^ (h >> np.uint64(29))
    return np.float32(h >> np.uint64(40)) * np.float32(1.0 / (1 << 24))


@njit(cache=True, nogil=True)   # nogil: the two eyes are textured on two threads at once
def _octave(out, points, cell, weight, salt, p0, p1, p2):
    """Adds ``weight`` × the value noise of one octave at each point to ``out`` (float32). One pass
    over the points instead of numpy's two dozen whole-array temporaries: the stereo pair's
    texture was two thirds of its rendering time. The arithmetic is numpy's, in its order and
    precision (float64 lattice coordinates, float32 weights and sums, wrapping uint64 hashes), so
    the images are the same to the bit."""
    one = np.float32(1.0)
    w = np.float32(weight)
    for k in range(points.shape[0]):
        sx, x0, x1 = _axis(points[k, 0], cell, p0)
        sy, y0, y1 = _axis(points[k, 1], cell, p1)
        sz, z0, z1 = _axis(points[k, 2], cell, p2)
        total = np.float32(0.0)
        for dx in range(2):
            hx = x1 if dx else x0
            wx = sx if dx else one - sx
            for dy in range(2):
                hxy = hx ^ (y1 if dy else y0) ^ salt
                wxy = wx * (sy if dy else one - sy)
                total = total + wxy * (one - sz) * _mix01(hxy ^ z0)
                total = total + wxy * sz * _mix01(hxy ^ z1)
        out[k] = out[k] + w * total


def value_noise(points: np.ndarray, cell: float, seed: int = 0) -> np.ndarray:
    """Smooth 3-D value noise in [0, 1] at ``points`` (N×3, m): random values on a cubic lattice of
    ``cell`` metres (deterministic for a seed, a splitmix64-like hash of the lattice corner),
    blended with smoothstep weights."""
    out = np.zeros(len(points), dtype=np.float32)
    _octave(out, np.ascontiguousarray(points, dtype=np.float64), float(cell), 1.0, _salt(seed), *_PRIMES)
    return out


def albedo(points: np.ndarray, seed: int = 0, octaves=OCTAVES) -> np.ndarray:
    """The world-fixed grey albedo (about 0.2–0.8) at world points (N×3)."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    v = np.zeros(len(pts), dtype=np.float32)
    for n, (cell, w) in enumerate(octaves):
        _octave(v, pts, float(cell), float(w), _salt(seed + n), *_PRIMES)
    v /= np.float32(sum(w for _, w in octaves))
    # Sums of octaves crowd around 0.5: stretch the contrast so features stand out.
    return np.clip(0.5 + 2.2 * (v - 0.5), 0.0, 1.0) * 0.6 + 0.2


@lru_cache(maxsize=8)
def _sand_threshold(cell: float, seed: int, fraction: float) -> float:
    """The level of the sand pattern's value noise above which ``fraction`` of the ground lies (value
    noise is not uniform: it crowds round 0.5), from a fixed sample of the plane."""
    pts = np.random.default_rng(12345).uniform(-2000 * cell, 2000 * cell, (200_000, 3))
    pts[:, 2] = 0.0
    return float(np.quantile(value_noise(pts, cell, seed), 1.0 - fraction))


def sand_cover(points: np.ndarray, surface: Surface, seed: int = 0) -> np.ndarray:
    """How much of each ground point (N×3, world) is under sand, 0–1 (soft-edged patches)."""
    if surface.sand_fraction <= 0:
        return np.zeros(len(points), dtype=np.float32)
    flat = np.ascontiguousarray(points, dtype=np.float64).copy()
    flat[:, 2] = 0.0                        # patches on the plane: the same sand up a bump
    v = value_noise(flat, surface.sand_cell_m, seed + 1000)
    t = _sand_threshold(surface.sand_cell_m, seed + 1000, surface.sand_fraction)
    return np.clip((v - t) / 0.04 + 0.5, 0.0, 1.0) if surface.sand_fraction < 1 else np.ones_like(v)


def ground_albedo(points: np.ndarray, surface: Surface, seed: int = 0) -> np.ndarray:
    """The soil's albedo (``albedo``), faint and a little brighter where sand lies."""
    a = albedo(points, seed)
    m = sand_cover(points, surface, seed)
    return a + m * (surface.sand_albedo + (a - 0.5) * surface.sand_contrast - a)


def sun_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Unit vector towards the sun in the world (x east, y north, z up; azimuth from north towards east)."""
    return sun.direction(elevation_deg, azimuth_deg)


def _rover_shadow(origins: np.ndarray, towards_sun: np.ndarray, world_from_base: RigidTransform,
                  box: tuple[tuple[float, float, float], tuple[float, float, float]]) -> np.ndarray:
    """Whether each ray from ``origins`` (N×3, world) towards the sun passes through the rover's
    box (base_link): a slab test, on the points near enough to be in its shadow at all."""
    lo, hi = np.array(box[0]), np.array(box[1])
    m = world_from_base.as_matrix()
    rot, t = m[:3, :3], m[:3, 3]
    out = np.zeros(len(origins), dtype=bool)
    # A shadow reaches no further than the box's top over the ground along the sun's slope.
    rise = max(float(towards_sun[2]), 1e-3) / max(math.hypot(towards_sun[0], towards_sun[1]), 1e-9)
    reach = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))[:2])) + (hi[2] - lo[2] + 0.5) / rise
    d2 = (origins[:, 0] - t[0]) ** 2 + (origins[:, 1] - t[1]) ** 2
    near = np.flatnonzero(d2 < reach * reach)
    if len(near) == 0:
        return out
    o = (origins[near] - t) @ rot                 # into base_link
    d = rot.T @ towards_sun
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1, t2 = (lo - o) * inv, (hi - o) * inv
    enter = np.fmax.reduce(np.fmin(t1, t2), axis=1)
    leave = np.fmin.reduce(np.fmax(t1, t2), axis=1)
    out[near] = leave >= np.maximum(enter, 0.0)
    return out


def radiance(hits: dict[str, np.ndarray], towards_sun: np.ndarray, light: Light, surface: Surface,
             lit: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
    """What each pixel of a ``cast_pinhole`` result receives (H×W), in units of sunlit white flat
    ground's with the sun overhead: albedo × (sun · max(0, n · s) where lit + the sky's share ×
    (1 + n_z) / 2); the sky where no ray hits. ``lit`` (over the hits): not in a shadow."""
    hit = hits["ids"] >= 0
    sin_e = max(float(towards_sun[2]), 0.0)
    direct_scale = 1.0 if sin_e > 0 else 0.0
    diffuse_flat = sin_e * light.sky_share / (1.0 - light.sky_share)   # the sky's light on flat ground
    out = np.full(hit.shape, light.sky_brightness * (sin_e + diffuse_flat), dtype=np.float32)
    pts, normals, ids = hits["points"][hit], hits["normals"][hit], hits["ids"][hit]
    direct = direct_scale * np.clip(normals @ towards_sun, 0.0, None)
    if lit is not None:
        direct = direct * lit
    ground = ids == 0
    rock = ~ground
    a = np.empty(len(pts), dtype=np.float32)
    a[rock] = albedo(pts[rock], seed)
    a[ground] = ground_albedo(pts[ground], surface, seed)
    out[hit] = a * (direct + diffuse_flat * (1.0 + normals[:, 2]) / 2.0)
    return out


class StereoRenderer:
    """The stereo pair without the process: a scene, ``StereoCamera.Params`` and the world (its
    light and surface; by default the one ``params.world`` names); ``render`` gives the left and
    right mono8 images from a base_link pose in the world at a stamp."""

    def __init__(self, scene, params: "StereoCamera.Params", world: WorldConfig | None = None):
        p = self.params = params
        self.scene = scene
        world = world or load_world(p.world)
        self.light, self.surface = world.light, world.surface
        self.rng = np.random.default_rng(p.seed)
        self.k = intrinsics(p.width, p.height, p.hfov_deg)
        self.rays = pixel_rays(self.k, p.width, p.height)
        self.mount = mount_transform(p.mount_xyz, p.tilt_deg)
        half = p.baseline_m / 2
        self.eyes = {"left": RigidTransform(np.array([0.0, half, 0.0])),
                     "right": RigidTransform(np.array([0.0, -half, 0.0]))}
        self.base_from_optical = {side: self.mount @ eye @ OPTICAL_FROM_LINK for side, eye in self.eyes.items()}
        self.exposure = AutoExposure(p.exposure)
        self.first_stamp: int | None = None
        self._eyes = ThreadPoolExecutor(max_workers=2, thread_name_prefix="stereo-eye")
        # open3d commits (builds) the scene on its first cast, unguarded: do it here, on one thread,
        # before the eyes cast into it at once. Without a scene the renderer still knows its rig
        # (camera_infos, base_from_optical), as the odometry's benches use it.
        if scene is not None:
            cast_pinhole(scene, RigidTransform(), self.rays[:1, :1], surface=False)

    def sun_at(self, stamp: int) -> np.ndarray:
        """Unit vector towards the sun at ``stamp`` (ns): the camera's fixed sun if its params pin
        one, else the world's, moving on from the first frame rendered."""
        p = self.params
        if self.first_stamp is None:
            self.first_stamp = stamp
        elevation, azimuth = sun.horizon(self.light, (stamp - self.first_stamp) * 1e-9)
        return sun_direction(azimuth if p.sun_azimuth_deg is None else p.sun_azimuth_deg,
                             elevation if p.sun_elevation_deg is None else p.sun_elevation_deg)

    def light_eye(self, world_from_optical: RigidTransform, world_from_base: RigidTransform | None,
                  towards_sun: np.ndarray) -> np.ndarray:
        """What each pixel of one camera receives (H×W radiance, ``radiance``'s units); the rover
        shades the ground only where its pose (``world_from_base``) is given."""
        p = self.params
        hits = cast_pinhole(self.scene, world_from_optical, self.rays)
        lit = None
        if p.shadows and towards_sun[2] > 0:
            import open3d as o3d
            hit = hits["ids"] >= 0
            pts = hits["points"][hit] + hits["normals"][hit] * np.float32(0.01)   # off the surface
            rays = np.empty((len(pts), 6), dtype=np.float32)
            rays[:, :3], rays[:, 3:] = pts, towards_sun.astype(np.float32)
            shadowed = self.scene.test_occlusions(o3d.core.Tensor.from_numpy(rays),
                                                  tfar=p.shadow_reach_m).numpy().astype(bool)
            if p.rover_shadow_box is not None and world_from_base is not None:
                shadowed |= _rover_shadow(pts.astype(np.float64), towards_sun, world_from_base, p.rover_shadow_box)
            lit = (~shadowed).astype(np.float32)
        return radiance(hits, towards_sun, self.light, self.surface, lit, p.texture_seed)

    def render_eye(self, world_from_optical: RigidTransform, stamp: int = 0,
                   world_from_base: RigidTransform | None = None) -> np.ndarray:
        """The mono8 image (H×W uint8) of one camera at an optical-frame pose in the world, exposed
        alone (its own auto-exposure step); without ``world_from_base``, no shadow of the rover."""
        light = self.light_eye(world_from_optical, world_from_base, self.sun_at(stamp))
        return self.exposure.image(light, self.exposure.meter(light), self.rng)

    def render(self, world_from_base: RigidTransform, stamp: int = 0) -> dict[str, np.ndarray]:
        """Both images at ``stamp`` (ns); one exposure for the pair, metered on the left eye."""
        towards_sun = self.sun_at(stamp)
        # The eyes on two threads: open3d's casts and the texture's numba passes release the GIL,
        # so the pair costs a little more than one eye's wall time (one core each, no more).
        light = dict(zip(self.base_from_optical, self._eyes.map(
            lambda t: self.light_eye(world_from_base @ t, world_from_base, towards_sun),
            self.base_from_optical.values())))
        gain = self.exposure.meter(light["left"])
        return {side: self.exposure.image(v, gain, self.rng) for side, v in light.items()}

    def camera_infos(self, stamp: int) -> dict[str, CameraInfo]:
        p = self.params
        return {"left": camera_info(Header(stamp=stamp, frame_id=p.left_frame), self.k, p.width, p.height),
                "right": camera_info(Header(stamp=stamp, frame_id=p.right_frame), self.k, p.width, p.height,
                                     tx=-self.k[0, 0] * p.baseline_m)}


class StereoCamera(RayCastSensor):
    """Simulated T265-like stereo pair (64 mm baseline) rendering grey images of the mars_world
    meshes with a world-fixed texture and sun shading, following the rover's ground truth on TF."""

    class Params(SensorFrames):
        world: str = Field(str(DEFAULT_WORLD), description="world YAML file (the simulator's)")
        rate_hz: float = Field(2.0, gt=0, le=30, description="image pairs per second")
        width: int = Field(424, ge=2, le=848, description="pixels; the T265 has 848×800")
        height: int = Field(400, ge=2, le=800, description="pixels")
        hfov_deg: float = Field(100.0, gt=0, le=150, description="horizontal field of view of the (undistorted "
                                "pinhole) images; the T265's fisheye sees 163°")
        baseline_m: float = Field(0.064, gt=0, description="distance between the eyes (T265: 64 mm)")
        sun_azimuth_deg: float | None = Field(None, description="pin the sun's azimuth (from north towards "
                                              "east, degrees); None: the world's sun, moving over the run")
        sun_elevation_deg: float | None = Field(None, ge=-90, le=90, description="pin the sun's elevation; None: "
                                                "the world's")
        shadows: bool = Field(True, description="cast shadows: a ray from each seen point towards the sun")
        shadow_reach_m: float = Field(15.0, gt=0, description="a shadow ray looks this far for what blocks the "
                                      "sun (a 3 m-tall boulder's shadow is 5.6 m long with the sun 28° up); shorter "
                                      "is cheaper")
        rover_shadow_box: tuple[tuple[float, float, float], tuple[float, float, float]] | None = Field(
            ((-0.33, -0.25, -0.065), (0.33, 0.25, 0.2)), description="the rover's envelope in base_link "
            "(min corner, max corner, m) that shades the ground; None: the rover casts no shadow")
        exposure: Exposure = Field(default_factory=Exposure)
        texture_seed: int = Field(0, description="seed of the world-fixed texture")
        seed: int = Field(0, description="pixel noise seed")
        mount_xyz: tuple[float, float, float] = Field((0.28, 0.0, 0.14),
                                                      description="stereo_camera_link in base_link, m")
        tilt_deg: float = Field(5.0, ge=-90, le=90, description="pitch down of the pair, degrees")
        link_frame: str = "stereo_camera_link"
        left_link: str = "stereo_left_link"
        right_link: str = "stereo_right_link"
        left_frame: str = "stereo_left_optical_frame"
        right_frame: str = "stereo_right_optical_frame"

    # Every sample counts (see RayCastSensor): block rather than drop on a congested link.
    outputs = {"left_image": Output(Image, key="left/image_raw", block=True),
               "right_image": Output(Image, key="right/image_raw", block=True),
               "left_info": Output(CameraInfo, key="left/camera_info", block=True),
               "right_info": Output(CameraInfo, key="right/camera_info", block=True)}

    samples_are = "images"

    def setup(self, scene) -> list[tuple[str, str, RigidTransform]]:
        p = self.params
        self.renderer = r = StereoRenderer(scene, p)
        return [(p.base_frame, p.link_frame, r.mount), (p.link_frame, p.left_link, r.eyes["left"]),
                (p.link_frame, p.right_link, r.eyes["right"]), (p.left_link, p.left_frame, OPTICAL_FROM_LINK),
                (p.right_link, p.right_frame, OPTICAL_FROM_LINK)]

    def sample_at(self, stamp: int, base: RigidTransform) -> None:
        images, infos = self.renderer.render(base, stamp), self.renderer.camera_infos(stamp)
        for side in ("left", "right"):
            self.publish(f"{side}_image", Image.from_array(images[side], "mono8", infos[side].header))
            self.publish(f"{side}_info", infos[side])
