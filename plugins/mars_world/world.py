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

The navigation worlds (``worlds/nav_*.yaml``) add two things the default world does without:
rocks whose sizes follow a measured size-frequency law (``rock_field.size_frequency``, see
:class:`SizeFrequency`) and relief features in the ground (``ground.features``: :class:`Crater`,
:class:`Mesa`). A world that sets neither builds and dumps exactly as before they existed. Their
ground truth for scoring (blocked cells, clearance to rocks) is :mod:`sojourn.plugins.mars_world.truth`.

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
from pydantic import BaseModel, ConfigDict, Field, model_serializer, model_validator

from sojourn.core.config import ConfigError, load_model

DEFAULT_WORLD = Path(__file__).resolve().parent / "worlds" / "rock_field.yaml"

Vec2 = tuple[float, float]


class WorldError(ConfigError):
    """A world file that cannot be used; one ``file:line:col: field: reason`` per problem."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")  # a misspelt field must be an error


# -- configuration -----------------------------------------------------------------------------

class Crater(_Model):
    """A simple (bowl-shaped) impact crater added to the ground, radially symmetric about ``center``.
    With s = r − radius_m the distance beyond the rim crest:

        inside (r < R):  −depth + (depth + rim_height) · (r/R)³       a bowl, steepest just inside the crest
        outside:         rim_height · ((1 + s/w)⁻³ − 5⁻³) / (1 − 5⁻³) up to s = 4w, then 0

    Outside, the ejecta thins as the cube of the distance, as McGetchin, Settle & Head (1973,
    "Radial thickness variation in impact crater ejecta", Earth Planet. Sci. Lett. 20, 226–236)
    found round lunar, terrestrial and experimental craters (there in r/R; here in 1 + s/w, so that
    ``rim_width_m`` sets how wide the raised rim is); the offset brings it to exactly 0 at 4 w.
    The inner wall is steepest at the crest: atan(3 (depth + rim_height) / R)."""

    kind: Literal["crater"]
    center: Vec2 = Field(description="x, y of the crater's centre, m")
    radius_m: float = Field(gt=0, description="radius of the rim crest")
    depth_m: float = Field(gt=0, description="the floor's depth below the surrounding ground")
    rim_height_m: float = Field(ge=0, description="the crest's height above the surrounding ground")
    rim_width_m: float = Field(gt=0, description="the rim's outer flank falls to 1/8 of the rim height this far "
                                                 "beyond the crest, and to 0 at 4 ×")

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        r = np.hypot(x - self.center[0], y - self.center[1])
        inside = -self.depth_m + (self.depth_m + self.rim_height_m) * (r / self.radius_m) ** 3
        s = np.clip((r - self.radius_m) / self.rim_width_m, 0, 4)
        outside = self.rim_height_m * ((1 + s) ** -3 - 5.0**-3) / (1 - 5.0**-3)
        return np.where(r < self.radius_m, inside, outside)

    def extent(self) -> tuple[float, float, float, float]:
        """x min, x max, y min, y max of where it changes the ground."""
        reach = self.radius_m + 4 * self.rim_width_m
        return (self.center[0] - reach, self.center[0] + reach, self.center[1] - reach, self.center[1] + reach)


class Mesa(_Model):
    """A flat-topped hill with flanks at one angle all round: the height falls by tan(flank) per metre
    of horizontal distance from the top's rectangle. A top of (L, 0) makes a ridge, (0, 0) a cone."""

    kind: Literal["mesa"]
    center: Vec2 = Field(description="x, y of the top's centre, m")
    top: Vec2 = Field((0.0, 0.0), description="length and width of the flat top, m")
    yaw_deg: float = Field(0.0, description="direction of the top's length, anticlockwise from +x")
    height_m: float = Field(gt=0, description="of the top above the surrounding ground")
    flank_deg: float = Field(gt=0, lt=80, description="slope of the flanks")

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        dx, dy = x - self.center[0], y - self.center[1]
        u = np.maximum(np.abs(c * dx + s * dy) - self.top[0] / 2, 0)
        v = np.maximum(np.abs(-s * dx + c * dy) - self.top[1] / 2, 0)
        return np.maximum(self.height_m - np.hypot(u, v) * math.tan(math.radians(self.flank_deg)), 0)

    def extent(self) -> tuple[float, float, float, float]:
        c, s = abs(math.cos(math.radians(self.yaw_deg))), abs(math.sin(math.radians(self.yaw_deg)))
        run = self.height_m / math.tan(math.radians(self.flank_deg))
        hx, hy = c * self.top[0] / 2 + s * self.top[1] / 2 + run, s * self.top[0] / 2 + c * self.top[1] / 2 + run
        return (self.center[0] - hx, self.center[0] + hx, self.center[1] - hy, self.center[1] + hy)


Feature = Annotated[Union[Crater, Mesa], Field(discriminator="kind")]


class Ground(_Model):
    size: Vec2 = Field((200.0, 200.0), description="x, y extent in metres, centred on the origin")
    relief_m: float = Field(0.15, ge=0, le=2.0, description="relief amplitude: the noise stays within ±relief_m "
                                                             "(the features add to it)")
    relief_wavelength_m: float = Field(12.0, gt=0, description="size of the largest bumps")
    fine_cell_m: float = Field(0.25, gt=0, description="grid step over the rock field, the features and a margin")
    coarse_cell_m: float = Field(10.0, gt=0, description="grid step elsewhere, to keep the mesh small")
    fine_margin_m: float = Field(5.0, ge=0, description="the fine grid reaches this far beyond the rock field")
    features: list[Feature] = Field(default_factory=list, description="relief added to the noise: craters "
                                    "{kind: crater, center, radius_m, depth_m, rim_height_m, rim_width_m} and "
                                    "mesas {kind: mesa, center, top, yaw_deg, height_m, flank_deg}")

    @model_serializer(mode="wrap")
    def _omit_no_features(self, handler):
        # A world without features dumps as before they existed: its JSON keys the simulator's cache.
        out = handler(self)
        if not self.features:
            out.pop("features", None)
        return out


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


class SizeFrequency(_Model):
    """Rock diameters from the size-frequency model of Golombek & Rapp (1997, "Size-frequency
    distributions of rocks on Mars and Earth analog sites: implications for future landed
    missions", J. Geophys. Res. 102(E2), 4117–4129), fitted to the rock counts of the Viking
    landing sites and Earth analogues. The fraction of the ground covered by rocks of diameter ≥ D
    (m) is

        F_k(D) = k · exp(−q(k) · D),    q(k) = 1.79 + 0.152 / k

    where k is the fraction covered by rocks of any size (measured: about 0.19 at the Pathfinder
    landing site, 0.05 at Spirit's, 0.02 at Phoenix's). A rock of diameter D covers πD²/4, so there are

        n(D) = −dF/dD · 4 / (πD²) = (4qk/π) · e^(−qD) / D²       rocks per m² per m of diameter,

    and over an area A the expected count between d_min and d_max is A · (4qk/π) · [G(d_max) − G(d_min)]
    with G(D) = −e^(−qD)/D + q·E₁(qD) (E₁ the exponential integral), which is also the
    distribution's cumulative, drawn from by inverse transform sampling. D is the diameter seen from
    above: a rock's footprint is an ellipse of axes a, b with ab = D²/4, so that it covers πD²/4."""

    model: Literal["golombek"] = Field("golombek", description="the size-frequency law (one so far)")
    k: float = Field(gt=0, le=0.5, description="fraction of the ground covered by rocks of any size")
    d_min_m: float = Field(0.35, gt=0, description="smallest diameter made: smaller rocks are not placed")
    d_max_m: float = Field(5.0, gt=0, description="largest diameter")
    name: str = Field("rock", description="prefix of the meshes' names; rock_0 is the largest")
    lod_m: tuple[float, float] = Field((0.6, 1.5), description="rocks narrower than the first get 1 icosphere "
                                       "subdivision (80 triangles), than the second 2 (320), the rest 3 (1280)")

    @model_validator(mode="after")
    def _ordered(self) -> "SizeFrequency":
        if self.d_max_m <= self.d_min_m:
            raise ValueError("d_max_m must exceed d_min_m")
        if self.lod_m[0] > self.lod_m[1]:
            raise ValueError("lod_m must be in increasing order")
        return self

    @property
    def q(self) -> float:
        return 1.79 + 0.152 / self.k

    def covered_fraction(self, d):
        """F_k(D): the fraction of the ground covered by rocks of diameter ≥ d."""
        return self.k * np.exp(-self.q * np.asarray(d, dtype=np.float64))

    def number_density(self, d):
        """n(D): rocks per m² per m of diameter."""
        d = np.asarray(d, dtype=np.float64)
        return 4 * self.q * self.k / math.pi * np.exp(-self.q * d) / d**2

    def _integral(self, d):
        from scipy.special import exp1  # here: most worlds never need scipy, and every sensor imports this module

        d = np.asarray(d, dtype=np.float64)
        return 4 * self.q * self.k / math.pi * (-np.exp(-self.q * d) / d + self.q * exp1(self.q * d))

    def expected_count(self, area_m2: float) -> float:
        """Rocks expected on ``area_m2`` with diameters in [d_min_m, d_max_m]."""
        return float(area_m2 * (self._integral(self.d_max_m) - self._integral(self.d_min_m)))

    def draw(self, rng: np.random.Generator, area_m2: float) -> np.ndarray:
        """Diameters for ``area_m2``, largest first: a Poisson count about the expected one, each by
        inverse transform on a table of the cumulative (geometric steps: the density falls as 1/D²)."""
        table = np.geomspace(self.d_min_m, self.d_max_m, 4097)
        cumulative = self._integral(table) - self._integral(self.d_min_m)
        u = rng.uniform(0, cumulative[-1], rng.poisson(self.expected_count(area_m2)))
        return np.sort(np.interp(u, cumulative, table))[::-1]

    def subdivisions(self, d: float) -> int:
        return 1 if d < self.lod_m[0] else 2 if d < self.lod_m[1] else 3


class RockField(_Model):
    center: Vec2 = Field((0.0, 0.0), description="centre of the field in the world, m")
    size: Vec2 = Field((30.0, 25.0), description="x, y extent, m")
    rocks: list[RockClass] = Field(default_factory=lambda: [
        RockClass(name="large", count=4, size_m=5.0), RockClass(name="medium", count=20, size_m=2.0),
        RockClass(name="small", count=60, size_m=0.5, subdivisions=2)],
        description="scattered inside the ring, placed in this order (largest first packs best)")
    size_frequency: SizeFrequency | None = Field(None, description="rocks added after ``rocks``, over the whole "
                                                 "field (not only inside the ring), their diameters drawn from a "
                                                 "size-frequency law; write rocks: [] for a field of these alone")
    placed: list[PlacedRock] = Field(default_factory=list, description="hand-placed rocks, placed first")
    ring: Ring = Field(default_factory=Ring)
    overhangs: Overhangs = Field(default_factory=Overhangs)
    min_gap_m: float = Field(0.3, ge=0, description="least distance between two rocks' footprints")
    flatten: Vec2 = Field((0.4, 0.7), description="height / width, drawn from this range")
    roughness: float = Field(0.2, ge=0, lt=0.5, description="radial noise on the rock surface, fraction of radius")
    bury: float = Field(0.2, ge=0, lt=0.9, description="fraction of a rock's height below the ground")

    @model_validator(mode="after")
    def _distinct_names(self) -> "RockField":
        if self.size_frequency and self.size_frequency.name in {rc.name for rc in self.rocks}:
            raise ValueError(f"size_frequency.name {self.size_frequency.name!r} is also a rock class's name")
        return self

    @model_serializer(mode="wrap")
    def _omit_no_size_frequency(self, handler):
        # As Ground's features: a field without it dumps as before it existed.
        out = handler(self)
        if self.size_frequency is None:
            out.pop("size_frequency", None)
        return out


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


class Light(_Model):
    """Where the sun stands over the run, and how much of the light the dusty sky gives
    (plugins/mars_world/sun.py). The defaults: Jezero crater at the equinox, 16:00 local solar
    time, the sun 28° up in the west-south-west and sinking about 15° of hour angle per Mars hour."""

    latitude_deg: float = Field(18.4, ge=-90, le=90, description="the site's latitude (Jezero crater 18.4° N)")
    declination_deg: float = Field(0.0, ge=-25.19, le=25.19, description="the sun's declination: within "
                                   "Mars's obliquity of ±25.19° over its year, 0 at the equinoxes")
    local_time_h: float = Field(16.0, ge=0, lt=24, description="local solar time at the run's first frame, in "
                                "Mars hours (24 to a sol of 88 775 s); the sun moves on with the sim time")
    sky_share: float = Field(0.35, ge=0, lt=1, description="share of the light on flat ground that comes from "
                             "the sky, not the sun's disc: on Mars the dust scatters a third to a half of it at "
                             "the usual optical depths of 0.3–0.6, so shadows are dim, not black")
    sky_brightness: float = Field(0.5, ge=0, description="the sky's radiance seen by a camera, as a share of "
                                  "that of sunlit white ground")
    fixed: bool = Field(False, description="hold the sun where it is at the first frame")


class Surface(_Model):
    """The ground's look for the cameras (no effect on its shape): patches of fine sand whose
    texture is faint, among the rubbly, well-textured soil."""

    sand_fraction: float = Field(0.25, ge=0, le=1, description="share of the ground under sand")
    sand_cell_m: float = Field(6.0, gt=0, description="size of the sand patches' pattern, m")
    sand_contrast: float = Field(0.5, ge=0, le=1, description="the texture's contrast on sand, as a share of "
                                 "the soil's (the stereo visual odometry holds at 0.5, loses its way in "
                                 "places at 0.3 and often at 0.15: docs/results.md)")
    sand_albedo: float = Field(0.55, ge=0, le=1, description="the sand's mean albedo (the soil's is 0.5)")


class WorldConfig(_Model):
    seed: int = Field(0, description="the same seed gives the same world")
    gravity: tuple[float, float, float] = Field((0.0, 0.0, -3.71), description="m/s², Mars")
    friction: float = Field(1.0, ge=0, description="wheel-soil friction coefficient μ (thesis §6.3.1)")
    ground: Ground = Field(default_factory=Ground)
    rock_field: RockField = Field(default_factory=RockField)
    clear: list[ClearArea] = Field(default_factory=lambda: [
        Circle(shape="circle", center=(0.0, 0.0), radius=2.0), Figure8(shape="figure8")],
        description="keep-out areas no rock may reach into: the start pose, the drive's track, open spaces")
    light: Light = Field(default_factory=Light, description="the sun and the sky (cameras only)")
    surface: Surface = Field(default_factory=Surface, description="the ground's look (cameras only)")

    def geometry_json(self) -> str:
        """The fields that shape the meshes and the physics, as JSON: the key of cached worlds."""
        return self.model_dump_json(exclude={"light", "surface"})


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
    """Grid lines and heights. The grid is a tensor product, fine over the rock field (and the
    features) and coarse outside, so that it has no T-junctions (cracks a wheel or a ray could fall
    through)."""
    g, field = Ground.model_validate_json(ground_json), RockField.model_validate_json(field_json)
    extents = [f.extent() for f in g.features]

    def lines(axis: int) -> np.ndarray:
        half = g.size[axis] / 2
        lo = min([field.center[axis] - field.size[axis] / 2 - g.fine_margin_m] + [e[2 * axis] for e in extents])
        hi = max([field.center[axis] + field.size[axis] / 2 + g.fine_margin_m] + [e[2 * axis + 1] for e in extents])
        lo, hi = max(-half, lo), min(half, hi)
        segments = [(-half, lo, g.coarse_cell_m), (lo, hi, g.fine_cell_m), (hi, half, g.coarse_cell_m)]
        out = [np.linspace(a, b, max(1, math.ceil((b - a) / step - 1e-9)) + 1) for a, b, step in segments if b > a]
        return np.unique(np.concatenate(out))

    xs, ys = lines(0), lines(1)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    h = _relief(g, np.random.default_rng([seed, 1]), gx, gy)
    for feature in g.features:
        h += feature.height(gx, gy)
    return xs, ys, h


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


@lru_cache(maxsize=8)
def _outline_scale(subdivisions: int) -> float:
    """How much wider an icosphere must be for its outline seen from above to cover as much as the
    sphere's circle: its facets lie inside the sphere (80 triangles cover 8 % less)."""
    vertices, triangles = _icosphere(subdivisions)
    u, v = (vertices[triangles[:, k], :2] - vertices[triangles[:, 0], :2] for k in (1, 2))
    # A closed surface covers its outline twice, from above and from below.
    covered = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]).sum() / 4
    return math.sqrt(math.pi / covered)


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
        if f.size_frequency is not None:
            self._size_frequency(f.size_frequency)
        return self.meshes

    def _size_frequency(self, sf: SizeFrequency, batch: int = 32, batches: int = 8) -> None:
        """The law's rocks, largest first, each at the first of up to batch × batches uniform
        points over the whole field where it is free (else left out). Hundreds of rocks: the test
        against the placed ones is vectorised, not ``_free``'s loop."""
        f = self.f
        rng = np.random.default_rng([self.cfg.seed, 3])  # its own stream: the other rocks' draws stay as they were
        lo, hi = np.subtract(f.center, np.divide(f.size, 2)), np.add(f.center, np.divide(f.size, 2))
        diameters = sf.draw(rng, f.size[0] * f.size[1])
        n = len(self.placed)
        centres, radii = np.empty((n + len(diameters), 2)), np.empty(n + len(diameters))
        for i, (c, r, _) in enumerate(self.placed):
            centres[i], radii[i] = c, r
        for k, d in enumerate(diameters.tolist()):
            aspect = rng.uniform(0.6, 1.0)  # b/a of the footprint's ellipse, ab = d²/4 (see SizeFrequency)
            subdivisions = sf.subdivisions(d)
            a = d / 2 * _outline_scale(subdivisions)
            semi = (a / math.sqrt(aspect), a * math.sqrt(aspect), d * rng.uniform(*f.flatten) / 2)
            v, tris = _rock_shape(rng, semi, f.roughness, subdivisions)
            v = _yaw(v, rng.uniform(0, 2 * math.pi))
            radius = float(np.hypot(v[:, 0], v[:, 1]).max())
            for _ in range(batches):
                xy = rng.uniform(lo, hi, (batch, 2))
                free = clear_distance(self.cfg, xy) >= radius
                if n:
                    gaps = np.hypot(*(xy[:, None, :] - centres[None, :n]).transpose(2, 0, 1)) - radii[:n]
                    free &= gaps.min(axis=1) >= radius + f.min_gap_m
                if free.any():
                    at = xy[int(np.argmax(free))]
                    self._settle(f"{sf.name}_{k}", v, tris, at, radius)
                    centres[n], radii[n] = at, radius
                    n += 1
                    break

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


def export_urdf(meshes: list[Mesh], folder: str | Path, name: str = "world",
                collision_tile_m: float | None = None) -> Path:
    """The OBJs and ``<folder>/<name>.urdf``: one link ``terrain`` holding every mesh as both
    collision and visual geometry, for DART's URDF loader (see the module's docstring).

    ``collision_tile_m``: the rocks collide as one mesh per square tile of this side instead
    (``rocks_<i>_<j>.obj``, the rocks whose outline's centre is in tile (i, j)), the visuals
    staying one per mesh. DART's ODE pays about 1.3 µs a step for every collision mesh, however
    small (Bullet about 0.3 µs): on nav_dense.yaml's 1145 rocks a step costs 7.8 × the default
    world's with one mesh per rock, and the same as the default world's with 10 m tiles. A
    contact then names the tile, not the rock."""
    folder = Path(folder)
    paths = export_obj(meshes, folder)
    if collision_tile_m is None:
        geometry = "".join(
            f'    <{tag}><geometry><mesh filename="./{p.name}"/></geometry></{tag}>\n'
            for p in paths for tag in ("collision", "visual"))
    else:
        collide = [p for m, p in zip(meshes, paths) if m.name == "ground"] + export_obj(
            _rock_tiles([m for m in meshes if m.name != "ground"], collision_tile_m), folder)
        geometry = "".join(f'    <collision><geometry><mesh filename="./{p.name}"/></geometry></collision>\n'
                           for p in collide)
        geometry += "".join(f'    <visual><geometry><mesh filename="./{p.name}"/></geometry></visual>\n'
                            for p in paths)
    urdf = folder / f"{name}.urdf"
    urdf.write_text(f'<?xml version="1.0"?>\n<robot name="{name}">\n  <link name="terrain">\n{geometry}'
                    "  </link>\n</robot>\n")
    return urdf


def _rock_tiles(rocks: list[Mesh], tile_m: float) -> list[Mesh]:
    """The rocks merged into one mesh per tile (ordered by tile), for collision only."""
    if tile_m <= 0:
        raise ValueError("collision_tile_m must be positive")
    tiles: dict[tuple[int, int], list[Mesh]] = {}
    for m in rocks:
        centre = (m.vertices[:, :2].min(axis=0) + m.vertices[:, :2].max(axis=0)) / 2
        tiles.setdefault(tuple(np.floor(centre / tile_m).astype(int).tolist()), []).append(m)
    out = []
    for (i, j), group in sorted(tiles.items()):
        offsets = np.cumsum([0] + [len(m.vertices) for m in group[:-1]])
        out.append(Mesh(f"rocks_{i}_{j}", np.vstack([m.vertices for m in group]),
                        np.vstack([m.triangles + k for m, k in zip(group, offsets)]).astype(np.int32)))
    return out


def raycasting_scene(meshes: list[Mesh]):
    """An open3d RaycastingScene of the meshes; ``cast_rays`` returns each ray's ``geometry_ids``
    in the order of ``meshes``."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.core.Tensor(m.vertices.astype(np.float32)),
                            o3d.core.Tensor(m.triangles.astype(np.uint32)))
    return scene
