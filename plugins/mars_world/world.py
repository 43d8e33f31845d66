"""The simulated Martian surface (thesis §6.3): a 200 × 200 m ground with gentle relief and a
seeded rock field of about 30 × 25 m, as triangle meshes shared by physics and sensors, so that
what the rover hits is what its sensors see.

    cfg = load_world("worlds/rock_field.yaml")      # WorldConfig; errors name file:line: field
    meshes = build_meshes(cfg)                      # [Mesh(name, vertices, triangles)], world frame
    z = height_at(cfg, x, y)                        # the ground mesh's height, to place the rover
    scene = raycasting_scene(meshes)                # open3d, for the sensor plugins
    export_obj(meshes, folder); export_urdf(meshes, folder)     # for DART

Every vertex is in the world frame (x east, y north, z up, REP-103/105), so no mesh carries a
pose of its own. The same file and seed always give the same meshes, bit for bit.

Loading into DART (dartpy 6.20). dartpy has no Python binding to build a MeshShape from arrays
or to load a mesh file on its own (``MeshShape`` wants an assimp ``aiScene``, which Python cannot
make), but its URDF loader reads OBJ files as mesh geometry. ``export_urdf`` writes one link,
``terrain``, with a ``<collision>`` and a ``<visual>`` per mesh, all at the identity pose::

    import dartpy as dart
    urdf = export_urdf(build_meshes(cfg), folder)          # writes the OBJs too
    loader = dart.utils.DartLoader()
    options = dart.utils.DartLoaderOptions()
    options.mDefaultRootJointType = dart.utils.DartLoaderRootJointType.FIXED   # default: FLOATING
    loader.setOptions(options)
    terrain = loader.parseSkeleton(urdf.as_uri())          # "file:///.../world.urdf"
    body = terrain.getBodyNode(0)
    for i in range(body.getNumShapeNodes()):               # URDF has no friction: set it here
        if (dynamics := body.getShapeNode(i).getDynamicsAspect()) is not None:  # the collision shapes
            dynamics.setFrictionCoeff(cfg.friction)
    world = dart.simulation.World()
    world.getConstraintSolver().setCollisionDetector(dart.collision.BulletCollisionDetector())
    world.setGravity(np.array(cfg.gravity))
    world.addSkeleton(terrain)

The collision detector matters: with DART's default, FCL, a sphere falls straight through these
meshes; Bullet (and ODE, slower) stop it at ``height_at`` + its radius. The loader resolves the
relative ``filename`` attributes against the URDF's own URI. tests/test_mars_world.py checks this.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from sojourn.core.config import ConfigError, load_model

DEFAULT_WORLD = Path(__file__).resolve().parent / "worlds" / "rock_field.yaml"

Vec2 = tuple[float, float]


class WorldError(ConfigError):
    """A world file that cannot be used; one ``file:line:col: field: reason`` per problem."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")  # a misspelt field must be an error


# -- configuration -----------------------------------------------------------------------------

class Ground(_Model):
    size: Vec2 = Field((200.0, 200.0), description="x, y extent in metres, centred on the origin")
    relief_m: float = Field(0.15, ge=0, le=2.0, description="relief amplitude: the ground stays within ±relief_m")
    relief_wavelength_m: float = Field(12.0, gt=0, description="size of the largest bumps")
    fine_cell_m: float = Field(0.25, gt=0, description="grid step over the rock field and its margin")
    coarse_cell_m: float = Field(10.0, gt=0, description="grid step elsewhere, to keep the mesh small")
    fine_margin_m: float = Field(5.0, ge=0, description="the fine grid reaches this far beyond the rock field")


class RockClass(_Model):
    name: str = Field(description="prefix of the meshes' names, e.g. small")
    count: int = Field(ge=0, description="how many to place; fewer when the field has no room left")
    size_m: float = Field(gt=0, description="typical width (horizontal diameter)")
    size_jitter: float = Field(0.3, ge=0, lt=1, description="width varies by ± this fraction")
    subdivisions: int = Field(3, ge=0, le=5, description="icosphere subdivisions: 20·4^n triangles")


class Ring(_Model):
    count: int = Field(18, ge=0, description="rocks round the field's edge (a squircle through its sides)")
    size_m: float = Field(4.0, gt=0, description="typical width")
    size_jitter: float = Field(0.3, ge=0, lt=1)
    subdivisions: int = Field(3, ge=0, le=5)


class Overhangs(_Model):
    count: int = Field(2, ge=0, description="slabs resting on two rocks, taking a place in the ring")
    slab: tuple[float, float, float] = Field((4.5, 1.8, 0.5), description="slab length, width, thickness, m")
    pillar_m: float = Field(1.4, gt=0, description="width of each supporting rock; the clearance is about this")


class PlacedRock(_Model):
    """A rock put by hand (a landmark, a test target); it is not checked against the clear areas."""

    name: str
    center: Vec2
    width_m: float = Field(gt=0, description="horizontal diameter; the rock is round seen from above")
    height_m: float = Field(gt=0, description="before burying")
    roughness: float | None = Field(None, ge=0, lt=0.5, description="default: the field's; 0 gives an ellipsoid")
    subdivisions: int = Field(3, ge=0, le=5)


class RockField(_Model):
    center: Vec2 = Field((0.0, 0.0), description="centre of the field in the world, m")
    size: Vec2 = Field((30.0, 25.0), description="x, y extent, m")
    rocks: list[RockClass] = Field(default_factory=lambda: [
        RockClass(name="large", count=4, size_m=5.0), RockClass(name="medium", count=20, size_m=2.0),
        RockClass(name="small", count=60, size_m=0.5, subdivisions=2)],
        description="scattered inside the ring, placed in this order (largest first packs best)")
    placed: list[PlacedRock] = Field(default_factory=list, description="hand-placed rocks, placed first")
    ring: Ring = Field(default_factory=Ring)
    overhangs: Overhangs = Field(default_factory=Overhangs)
    min_gap_m: float = Field(0.3, ge=0, description="least distance between two rocks' footprints")
    flatten: Vec2 = Field((0.4, 0.7), description="height / width, drawn from this range")
    roughness: float = Field(0.2, ge=0, lt=0.5, description="radial noise on the rock surface, fraction of radius")
    bury: float = Field(0.2, ge=0, lt=0.9, description="fraction of a rock's height below the ground")


class Circle(_Model):
    shape: Literal["circle"]
    center: Vec2
    radius: float = Field(gt=0)


class Box(_Model):
    shape: Literal["box"]
    center: Vec2
    size: Vec2 = Field(description="x, y extent, axis-aligned")


class Corridor(_Model):
    shape: Literal["corridor"]
    points: list[Vec2] = Field(min_length=2, description="centre line, a polyline")
    width: float = Field(gt=0)


class Figure8(_Model):
    """Two loops of ``loop_radius`` centred at ``center ± (loop_separation/2, 0)``, joined by two
    straights crossing at ``center``: the clear track of the figure-eight drive."""

    shape: Literal["figure8"]
    center: Vec2 = (0.0, 0.0)
    loop_separation: float = Field(14.0, gt=0, description="distance between the loops' centres")
    loop_radius: float = Field(4.0, gt=0)
    width: float = Field(3.0, gt=0, description="of the clear corridor")

    @model_validator(mode="after")
    def _loops_apart(self) -> "Figure8":
        if self.loop_separation <= 2 * self.loop_radius:
            raise ValueError("loop_separation must exceed 2 × loop_radius (the straights cross between the loops)")
        return self

    def centerline(self, step_m: float = 0.1) -> np.ndarray:
        """The track's centre line, (N, 2), starting at ``center`` heading up-right (+x, +y),
        round the right loop clockwise, back through ``center``, round the left loop anticlockwise."""
        d, r = self.loop_separation / 2, self.loop_radius
        theta = math.asin(r / d)                     # the straights' angle to the x axis
        tangent = math.sqrt(d * d - r * r)           # length from the crossing to a loop
        c = np.array(self.center)
        parts = []
        for side in (1, -1):                         # right loop, then left loop
            u = np.array([side * math.cos(theta), math.sin(theta)])
            line = np.linspace(0, tangent, max(2, int(tangent / step_m)))[:, None] * u
            # From the upper tangent point round the far side to the lower one.
            a0 = math.pi / 2 + side * theta
            sweep = math.pi + 2 * theta
            a = a0 - side * np.linspace(0, sweep, max(8, int(sweep * r / step_m)))
            arc = np.column_stack([side * d + r * np.cos(a), r * np.sin(a)])
            v = np.array([side * math.cos(theta), -math.sin(theta)])
            back = np.linspace(tangent, 0, max(2, int(tangent / step_m)))[:, None] * v
            parts += [line, arc, back]
        line = np.vstack(parts)
        return c + line[np.r_[True, np.hypot(*np.diff(line, axis=0).T) > 1e-9]]  # the parts share their ends


ClearArea = Annotated[Union[Circle, Box, Corridor, Figure8], Field(discriminator="shape")]


class WorldConfig(_Model):
    seed: int = Field(0, description="the same seed gives the same world")
    gravity: tuple[float, float, float] = Field((0.0, 0.0, -3.71), description="m/s², Mars")
    friction: float = Field(1.0, ge=0, description="wheel-soil friction coefficient μ (thesis §6.3.1)")
    ground: Ground = Field(default_factory=Ground)
    rock_field: RockField = Field(default_factory=RockField)
    clear: list[ClearArea] = Field(default_factory=lambda: [
        Circle(shape="circle", center=(0.0, 0.0), radius=2.0), Figure8(shape="figure8")],
        description="keep-out areas no rock may reach into: the start pose, the drive's track, open spaces")


def load_world(path: str | Path) -> WorldConfig:
    """Read a world YAML file (``"default"``: the packaged rock field); a bad field raises
    WorldError naming the file, line and field."""
    path = DEFAULT_WORLD if str(path) == "default" else Path(path)
    if not path.is_file():
        raise WorldError(f"{path}: no such world file")
    try:
        return load_model(path, WorldConfig, "world")
    except ConfigError as e:
        raise WorldError(str(e)) from None


# -- meshes -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in the world frame; triangles wind anticlockwise seen from outside."""

    name: str
    vertices: np.ndarray   # float64 (N, 3)
    triangles: np.ndarray  # int32 (M, 3)


def build_meshes(cfg: WorldConfig) -> list[Mesh]:
    """The ground first, then every rock (``ring_3``, ``overhang_0_slab``, ``medium_12``, ...)."""
    xs, ys, h = _ground_grid(cfg.ground.model_dump_json(), cfg.rock_field.model_dump_json(), cfg.seed)
    nx, ny = len(xs), len(ys)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    vertices = np.column_stack([gx.ravel(), gy.ravel(), h.ravel()])
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    v00 = (i * ny + j).ravel()
    v10, v01, v11 = v00 + ny, v00 + 1, v00 + ny + 1
    # Diagonal v00-v11 in every cell; height_at interpolates the same two triangles.
    triangles = np.vstack([np.column_stack([v00, v10, v11]), np.column_stack([v00, v11, v01])]).astype(np.int32)
    return [Mesh("ground", vertices, triangles), *_RockPlacer(cfg).place()]


def height_at(cfg: WorldConfig, x, y):
    """The ground mesh's height at (x, y) (scalars or arrays), exactly as a ray cast down sees it
    where no rock is. Outside the ground it is the edge's height."""
    xs, ys, h = _ground_grid(cfg.ground.model_dump_json(), cfg.rock_field.model_dump_json(), cfg.seed)
    return _interpolate(xs, ys, h, x, y)


def _interpolate(xs, ys, h, x, y):
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    i = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, len(xs) - 2)
    j = np.clip(np.searchsorted(ys, y, side="right") - 1, 0, len(ys) - 2)
    u = np.clip((x - xs[i]) / (xs[i + 1] - xs[i]), 0, 1)
    v = np.clip((y - ys[j]) / (ys[j + 1] - ys[j]), 0, 1)
    h00, h10, h01, h11 = h[i, j], h[i + 1, j], h[i, j + 1], h[i + 1, j + 1]
    z = np.where(u >= v, h00 + u * (h10 - h00) + v * (h11 - h10), h00 + v * (h01 - h00) + u * (h11 - h01))
    return float(z) if z.ndim == 0 else z


@lru_cache(maxsize=8)
def _ground_grid(ground_json: str, field_json: str, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid lines and heights. The grid is a tensor product, fine over the rock field and coarse
    outside, so that it has no T-junctions (cracks a wheel or a ray could fall through)."""
    g, field = Ground.model_validate_json(ground_json), RockField.model_validate_json(field_json)

    def lines(axis: int) -> np.ndarray:
        half = g.size[axis] / 2
        lo = max(-half, field.center[axis] - field.size[axis] / 2 - g.fine_margin_m)
        hi = min(half, field.center[axis] + field.size[axis] / 2 + g.fine_margin_m)
        segments = [(-half, lo, g.coarse_cell_m), (lo, hi, g.fine_cell_m), (hi, half, g.coarse_cell_m)]
        out = [np.linspace(a, b, max(1, math.ceil((b - a) / step - 1e-9)) + 1) for a, b, step in segments if b > a]
        return np.unique(np.concatenate(out))

    xs, ys = lines(0), lines(1)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return xs, ys, _relief(g, np.random.default_rng([seed, 1]), gx, gy)


def _relief(g: Ground, rng: np.random.Generator, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Smooth noise: three octaves of plane waves in random directions, bounded by ±relief_m."""
    z, total = np.zeros_like(x), 0.0
    for octave in range(3):
        k, a = 2 * math.pi * 2**octave / g.relief_wavelength_m, 0.5**octave
        for theta, phase in rng.uniform(0, 2 * math.pi, (6, 2)):
            z += a * np.sin(k * (math.cos(theta) * x + math.sin(theta) * y) + phase)
            total += a
    return g.relief_m * z / total


@lru_cache(maxsize=8)
def _icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere: vertices on the sphere, triangles anticlockwise from outside."""
    t = (1 + 5**0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
         (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5),
         (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, dtype=np.float64) / np.linalg.norm(p) for p in v]
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        f = [tri for a, b, c in f for tri in
             ((a, mid(a, b), mid(a, c)), (b, mid(b, c), mid(a, b)), (c, mid(a, c), mid(b, c)),
              (mid(a, b), mid(b, c), mid(a, c)))]
    return np.array(verts), np.array(f, dtype=np.int32)


def _rock_shape(rng: np.random.Generator, radii, roughness: float, subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """A rock centred on the origin: an icosphere with smooth radial noise, scaled to ``radii``.
    Radial noise keeps the surface star-shaped, so it never intersects itself."""
    d, tris = _icosphere(subdivisions)
    r = np.zeros(len(d))
    for freq, amp in ((1.5, 1.0), (3.0, 0.5), (6.0, 0.25)):
        for axis, phase in zip(rng.normal(size=(3, 3)), rng.uniform(0, 2 * math.pi, 3)):
            r += amp * np.sin(freq * d @ (axis / np.linalg.norm(axis)) + phase)
    r = 1 + roughness * r / 5.25  # 5.25 = 3 × (1 + 0.5 + 0.25): |noise| <= roughness
    return d * r[:, None] * np.asarray(radii), tris


def _yaw(points: np.ndarray, yaw: float) -> np.ndarray:
    """Points (N, 3) turned by ``yaw`` about z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return points @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


class _RockPlacer:
    """Rejection sampling of rock footprints (circles) against the clear areas and each other."""

    def __init__(self, cfg: WorldConfig):
        self.cfg, self.f = cfg, cfg.rock_field
        self.rng = np.random.default_rng([cfg.seed, 2])
        self.placed: list[tuple[np.ndarray, float, bool]] = []  # footprint centre, radius, in the ring
        self.meshes: list[Mesh] = []

    def place(self) -> list[Mesh]:
        f = self.f
        for p in f.placed:
            roughness = f.roughness if p.roughness is None else p.roughness
            radii = (p.width_m / 2, p.width_m / 2, p.height_m / 2)
            v, tris = _rock_shape(self.rng, radii, roughness, p.subdivisions)
            self._settle(p.name, v, tris, np.array(p.center), float(np.hypot(v[:, 0], v[:, 1]).max()))
        slots = self._ring_slots()
        overhangs = set()
        for n in self.rng.permutation(len(slots)).tolist():  # first, where an overhang fits
            if len(overhangs) < f.overhangs.count and self._overhang(f"overhang_{n}", *slots[n]):
                overhangs.add(n)
        for n, (xy, _) in enumerate(slots):
            if n not in overhangs:
                self._rock(f"ring_{n}", f.ring.size_m, f.ring.size_jitter, f.ring.subdivisions, lambda xy=xy: xy,
                           tries=1, ring=True)
        for rc in f.rocks:
            for k in range(rc.count):
                self._rock(f"{rc.name}_{k}", rc.size_m, rc.size_jitter, rc.subdivisions, self._inside)
        return self.meshes

    def _ring_slots(self) -> list[tuple[np.ndarray, float]]:
        """Points spread evenly (by arc length, jittered) on the squircle |x/a|⁴ + |y/b|⁴ = 1
        through the field's sides, with the tangent's direction."""
        f, n = self.f, self.f.ring.count
        if n == 0:
            return []
        t = np.linspace(0, 2 * math.pi, 2001)
        c, s = np.cos(t), np.sin(t)
        curve = np.column_stack([np.sign(c) * np.abs(c) ** 0.5, np.sign(s) * np.abs(s) ** 0.5]) * np.array(f.size) / 2
        arc = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(curve, axis=0).T))])
        at = (np.arange(n) + self.rng.uniform(-0.15, 0.15, n)) * arc[-1] / n
        k = np.clip(np.searchsorted(arc, at), 1, len(t) - 1)
        tangent = curve[k] - curve[k - 1]
        return [(np.array(f.center) + curve[i], math.atan2(d[1], d[0])) for i, d in zip(k, tangent)]

    def _inside(self) -> np.ndarray:
        """A point inside the ring, uniformly."""
        a, b = np.array(self.f.size) / 2
        while True:
            p = self.rng.uniform(-1, 1, 2)
            if (p**4).sum() < 0.8:  # keep clear of the ring's rocks' centres
                return np.array(self.f.center) + p * (a, b)

    def _free(self, xy: np.ndarray, radius: float, ring: bool = False) -> bool:
        if clear_distance(self.cfg, xy)[0] < radius:
            return False
        # The ring is a wall: its rocks may touch each other.
        return all(np.hypot(*(xy - c)) >= radius + r + self.f.min_gap_m
                   for c, r, in_ring in self.placed if not (ring and in_ring))

    def _make(self, width: float, flatten: float, subdivisions: int, stretch: float | None = None):
        """A rock's vertices about its own centre, yawed at random, and its footprint radius."""
        rx = width / 2
        ry = rx * (stretch if stretch is not None else self.rng.uniform(0.6, 1.0))
        v, tris = _rock_shape(self.rng, (rx, ry, width * flatten / 2), self.f.roughness, subdivisions)
        v = _yaw(v, self.rng.uniform(0, 2 * math.pi))
        return v, tris, float(np.hypot(v[:, 0], v[:, 1]).max())

    def _rock(self, name: str, size: float, jitter: float, subdivisions: int, where, tries: int = 200,
              ring: bool = False) -> None:
        width = size * self.rng.uniform(1 - jitter, 1 + jitter)
        v, tris, radius = self._make(width, self.rng.uniform(*self.f.flatten), subdivisions)
        for _ in range(tries):
            xy = where()
            if self._free(xy, radius, ring):
                self._settle(name, v, tris, xy, radius, ring)
                return

    def _settle(self, name: str, v: np.ndarray, tris: np.ndarray, xy: np.ndarray, radius: float,
                ring: bool = False) -> None:
        """Sink the rock so that ``bury`` of its height is below the lowest ground under it."""
        a = np.linspace(0, 2 * math.pi, 8, endpoint=False)
        ground = height_at(self.cfg, xy[0] + radius * np.cos(a), xy[1] + radius * np.sin(a)).min()
        height = v[:, 2].max() - v[:, 2].min()
        z = ground - v[:, 2].min() - self.f.bury * height
        self.meshes.append(Mesh(name, v + [xy[0], xy[1], z], tris))
        self.placed.append((xy, radius, ring))

    def _overhang(self, name: str, xy: np.ndarray, yaw: float) -> bool:
        """Two rocks with a slab across them, the slab's long axis along ``yaw``, if it fits."""
        o = self.f.overhangs
        length, width, thickness = o.slab
        slab, slab_tris, _ = self._make(length, thickness / length, 2, stretch=width / length)
        slab = _yaw(slab, yaw - math.atan2(*_principal(slab)[::-1]))  # long axis along yaw
        axis = np.array([math.cos(yaw), math.sin(yaw)])
        pillars = [(xy + side * axis * (length - o.pillar_m) / 2,
                    *self._make(o.pillar_m, self.rng.uniform(0.8, 1.0), 3)) for side in (-1, 1)]
        # One footprint for the whole overhang: the slab's, or the pillars' where they stick out.
        radius = max([float(np.hypot(slab[:, 0], slab[:, 1]).max())]
                     + [float(np.hypot(*(c - xy))) + r for c, _, _, r in pillars])
        if not self._free(xy, radius):
            return False
        for k, (c, v, tris, r) in enumerate(pillars):
            self._settle(f"{name}_pillar{k}", v, tris, c, r)
            self.placed.pop()
        # Rest the slab on the lower pillar, sunk into it a little so that the contact is solid.
        z = min(m.vertices[:, 2].max() for m in self.meshes[-2:]) - 0.15 - slab[:, 2].min()
        self.meshes.append(Mesh(f"{name}_slab", slab + [xy[0], xy[1], z], slab_tris))
        self.placed.append((xy, radius, False))
        return True


def _principal(v: np.ndarray) -> np.ndarray:
    """The horizontal direction of a point set's longest extent."""
    w, vec = np.linalg.eigh(np.cov(v[:, :2].T))
    return vec[:, np.argmax(w)]


def clear_distance(cfg: WorldConfig, xy) -> np.ndarray:
    """Distance from each point (N, 2) to the nearest keep-out area, 0 inside one."""
    p = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    return np.min([_distance(area, p) for area in cfg.clear], axis=0) if cfg.clear else np.full(len(p), np.inf)


def _distance(area, p: np.ndarray) -> np.ndarray:
    """Distance from points (N, 2) to a clear area (0 inside it)."""
    if isinstance(area, Circle):
        return np.maximum(0.0, np.hypot(*(p - area.center).T) - area.radius)
    if isinstance(area, Box):
        d = np.maximum(np.abs(p - area.center) - np.array(area.size) / 2, 0)
        return np.hypot(*d.T)
    line = np.array(area.points) if isinstance(area, Corridor) else _figure8_line(area.model_dump_json())
    return np.maximum(0.0, _polyline_distance(line, p) - area.width / 2)


@lru_cache(maxsize=8)
def _figure8_line(area_json: str) -> np.ndarray:
    return Figure8.model_validate_json(area_json).centerline()


def _polyline_distance(line: np.ndarray, p: np.ndarray, chunk: int = 1024) -> np.ndarray:
    a, ab = line[:-1], np.diff(line, axis=0)
    out = np.empty(len(p))
    for k in range(0, len(p), chunk):  # (points × segments) temporaries stay a few MB
        q = p[k:k + chunk, None, :]
        t = np.clip(((q - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
        out[k:k + chunk] = np.hypot(*np.moveaxis(a + t[..., None] * ab - q, -1, 0)).min(-1)
    return out


# -- output -------------------------------------------------------------------------------------

def export_obj(meshes: list[Mesh], folder: str | Path) -> list[Path]:
    """One Wavefront OBJ per mesh, ``<folder>/<name>.obj`` (vertices and faces only: DART's and
    open3d's loaders compute normals themselves)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for m in meshes:
        path = folder / f"{m.name}.obj"
        v = "\n".join(f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in m.vertices.tolist())
        f = "\n".join(f"f {a} {b} {c}" for a, b, c in (m.triangles + 1).tolist())
        path.write_text(f"# sojourn mars_world mesh {m.name}\n{v}\n{f}\n")
        paths.append(path)
    return paths


def export_urdf(meshes: list[Mesh], folder: str | Path, name: str = "world") -> Path:
    """The OBJs and ``<folder>/<name>.urdf``: one link ``terrain`` holding every mesh as both
    collision and visual geometry, for DART's URDF loader (see the module's docstring)."""
    folder = Path(folder)
    paths = export_obj(meshes, folder)
    geometry = "".join(
        f'    <{tag}><geometry><mesh filename="./{p.name}"/></geometry></{tag}>\n'
        for p in paths for tag in ("collision", "visual"))
    urdf = folder / f"{name}.urdf"
    urdf.write_text(f'<?xml version="1.0"?>\n<robot name="{name}">\n  <link name="terrain">\n{geometry}'
                    "  </link>\n</robot>\n")
    return urdf


def raycasting_scene(meshes: list[Mesh]):
    """An open3d RaycastingScene of the meshes; ``cast_rays`` returns each ray's ``geometry_ids``
    in the order of ``meshes``."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.core.Tensor(m.vertices.astype(np.float32)),
                            o3d.core.Tensor(m.triangles.astype(np.uint32)))
    return scene
