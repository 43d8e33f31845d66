"""Climbing benchmark: what the simulated rover gets over, measured in the simulator's own physics
(DART, the packaged rover.urdf, ODE contacts, Mars gravity 3.71 m/s², μ = 1, 1 ms steps), for the
hazard map's lethal thresholds.

    .venv/bin/python bench/climb.py                  # a few minutes
    .venv/bin/python bench/climb.py --quick          # smoke run: fewer heights and slopes, 0.2 m/s only
    .venv/bin/python bench/climb.py --detector bullet   # the same course with Bullet's contacts

The rover drives straight (the rover controller's wheel commands for v, ω = 0) at 0.2 and at
0.05 m/s, from rest, at:

1. a vertical step of height h (a box, across the whole track), square on and at 15°;
2. a mars_world rock (a placed rock, roughness 0, a fifth of it buried as in the rock field, as wide
   as 2.5 × its visible height h, so that its footprint is 2h across: a dome near a hemisphere), on
   the centre line (straddled: between the wheels, under the body) and under the left wheels;
3. a ramp of slope θ rising from flat ground (up, the toe included), a plane of slope θ driven up
   from rest on it, and one driven across along its contour (from rest on it).

Every surface is a triangle mesh exported as the simulator exports mars_world's (one URDF link,
OBJ files), so the wheels meet what they meet in the rock field: ODE's cylinder-trimesh contacts.
Contacts of the body (base_link, solar_panel, sensor_mount) come from the simulator's contact
tracking (sojourn.plugins.sim.contacts). A trial fails when the rover stalls (under 1 cm of
progress in 3 s), slides back 5 cm, tips (base_link over 60° from the surface's normal), runs out
of time or, under one side's wheels, gets past a rock without its wheels going over it (pushed
off it: ``around``); ``time s`` runs from the first touch of the obstacle to the last wheel over
it, ``speed %`` is the mean progress over that time against the command (what slip leaves), and
``tilt°`` base_link's largest tilt from the surface's normal under it.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sojourn.plugins.mars_world.world import Mesh, WorldConfig, build_meshes, export_urdf  # noqa: E402
from sojourn.plugins.rover_controller.kinematics import wheel_commands  # noqa: E402
from sojourn.plugins.sim import terrain  # noqa: E402
from sojourn.plugins.sim.contacts import BODY  # noqa: E402
from sojourn.plugins.sim.physics import MARS_GRAVITY, RoverPhysics  # noqa: E402
from sojourn.plugins.sojourner import RoverGeometry  # noqa: E402

G = RoverGeometry()
R = G.wheel_radius
SPEEDS = (0.2, 0.05)
CHUNK_S = 0.05            # how often a trial looks at the rover
STALL_S, STALL_M = 3.0, 0.01
SLIDE_BACK_M = 0.05
TIP_DEG = 60.0
BURY = 0.2                # the rock field's (worlds/rock_field.yaml)


# -- meshes -------------------------------------------------------------------------------------

def outward(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of a convex solid wound anticlockwise seen from outside: ODE's trimesh contacts
    take their normals from the winding."""
    c = vertices.mean(axis=0)
    tris = triangles.copy()
    for k, (a, b, d) in enumerate(tris):
        n = np.cross(vertices[b] - vertices[a], vertices[d] - vertices[a])
        if n @ (vertices[[a, b, d]].mean(axis=0) - c) < 0:
            tris[k] = (a, d, b)
    return vertices, tris.astype(np.int32)


def grid(x0: float, x1: float, y0: float, y1: float, cell: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """A flat ground at z = 0 as mars_world triangulates its own (two triangles a cell, normals up)."""
    xs, ys = np.arange(x0, x1 + 1e-9, cell), np.arange(y0, y1 + 1e-9, cell)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    v = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    ny = len(ys)
    i, j = np.meshgrid(np.arange(len(xs) - 1), np.arange(ny - 1), indexing="ij")
    v00 = (i * ny + j).ravel()
    v10, v01, v11 = v00 + ny, v00 + 1, v00 + ny + 1
    return v, np.vstack([np.column_stack([v00, v10, v11]), np.column_stack([v00, v11, v01])]).astype(np.int32)


def prism(polygon_xz, y0: float, y1: float) -> tuple[np.ndarray, np.ndarray]:
    """A convex polygon in the x-z plane, extruded from y0 to y1: a box, a wedge."""
    p = np.asarray(polygon_xz, dtype=float)
    n = len(p)
    v = np.array([(x, y, z) for y in (y0, y1) for x, z in p])
    tris = [(0, k, k + 1) for k in range(1, n - 1)] + [(n, n + k + 1, n + k) for k in range(1, n - 1)]
    for k in range(n):
        a, b = k, (k + 1) % n
        tris += [(a, b, n + b), (a, n + b, n + a)]
    return outward(v, np.array(tris))


def course(meshes: dict[str, tuple[np.ndarray, np.ndarray]], folder: Path, detector: str) -> RoverPhysics:
    """The rover at rest at the origin facing +x on the given meshes (the first one the ground)."""
    urdf = export_urdf([Mesh(name, v, t) for name, (v, t) in meshes.items()], folder)
    return RoverPhysics(terrain_urdf=urdf, gravity=MARS_GRAVITY, friction=1.0, detector=detector)


# -- a trial ------------------------------------------------------------------------------------

@dataclass
class Trial:
    result: str                   # "over", "holds" (across a slope, under 0.1 m/m sliding down), "slides"
    #                               (across, more), "around" (a rock: past it, not over it), "stalls",
    #                               "slides back", "tips", "time out"
    time_s: float = math.nan      # first touch of the obstacle to success
    speed: float = math.nan       # mean progress over that time / commanded speed
    tilt_deg: float = 0.0         # largest tilt of base_link from the surface's normal
    body: list[str] = field(default_factory=list)   # "link/obstacle" of each body contact
    extra: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.result in ("over", "holds")

    def cells(self) -> str:
        t = f"{self.time_s:7.1f}" if math.isfinite(self.time_s) else f"{'-':>7}"
        s = f"{100 * self.speed:7.0f}" if math.isfinite(self.speed) else f"{'-':>7}"
        return f"{self.result:<12}{t}{s}{self.tilt_deg:7.1f}  {', '.join(self.body) or '-'}"


def tilt_deg(physics: RoverPhysics, normal: np.ndarray) -> float:
    up = np.asarray(physics.base.getWorldTransform().rotation())[:, 2]
    return math.degrees(math.acos(max(-1.0, min(1.0, float(up @ normal)))))


def wheel_centres(physics: RoverPhysics) -> np.ndarray:
    return np.array([np.asarray(j.getChildBodyNode().getWorldTransform().translation()) for j in physics.wheels])


def drive(physics: RoverPhysics, v: float, *, progress, done, normal, max_s: float, obstacle: str | None = None,
          settle_s: float = 0.3) -> Trial:
    """Drive at v until ``done(physics)``; ``progress(physics)`` is the distance made good (m),
    ``normal(physics)`` the surface's unit normal under the rover (for the tilt)."""
    physics.run(settle_s)
    wheels, steering, _ = wheel_commands(v, 0.0, G)
    physics.command(wheels, steering)
    t0 = physics.time_s
    history: list[tuple[float, float]] = [(t0, progress(physics))]
    best, worst_tilt = -math.inf, 0.0
    highest = wheel_centres(physics)[:, 2].copy()  # each wheel centre's highest z
    touched = None                                 # (time, progress) of the first touch of the obstacle
    result = "time out"
    while physics.time_s - t0 < max_s:
        physics.run(CHUNK_S)
        t, s = physics.time_s, progress(physics)
        history.append((t, s))
        best = max(best, s)
        worst_tilt = max(worst_tilt, tilt_deg(physics, normal(physics)))
        highest = np.maximum(highest, wheel_centres(physics)[:, 2])
        if touched is None and obstacle is not None:
            first = [e.start_s for e in physics.contact_episodes if e.obstacle == obstacle]
            if first:   # within the last chunk: its progress is near enough
                touched = (min(first), history[-2][1])
        if done(physics):
            result = "over"
            break
        if worst_tilt > TIP_DEG:
            result = "tips"
            break
        if s < best - SLIDE_BACK_M:
            result = "slides back"
            break
        back = [h for h in history if h[0] <= t - STALL_S]
        if back and s - back[-1][1] < STALL_M:
            result = "stalls"
            break
    body = sorted({f"{e.link}/{e.obstacle}" for e in physics.contact_episodes if e.kind == BODY})
    trial = Trial(result, tilt_deg=worst_tilt, body=body, extra={"lift": highest - R})
    if result == "over":
        start_t, start_s = touched if touched is not None else history[0]
        trial.time_s = physics.time_s - start_t
        if trial.time_s > 0:
            trial.speed = (progress(physics) - start_s) / trial.time_s / v
    return trial


# -- the courses --------------------------------------------------------------------------------

def step_trial(h: float, v: float, yaw_deg: float, folder: Path, detector: str) -> Trial:
    face = 0.4                                     # front wheels 0.1 m short of it
    meshes = {"ground": grid(-2.0, 4.0, -1.5, 1.5), "step": prism([(face, -0.1), (4.0, -0.1), (4.0, h), (face, h)],
                                                                   -1.5, 1.5)}
    physics = course(meshes, folder, detector)
    yaw = math.radians(yaw_deg)
    physics.reset_pose(0.0, 0.0, yaw)
    heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])

    def done(p):
        w = wheel_centres(p)
        return bool(np.all(w[:, 2] > h + R - 0.01) and np.all(w[:, 0] > face + 0.02))
    return drive(physics, v, progress=lambda p: float(p.ground_truth().position @ heading), done=done,
                 normal=lambda p: np.array([0.0, 0.0, 1.0]), max_s=(0.4 + 0.8 / math.cos(yaw)) / v * 2.5 + 5,
                 obstacle="step")


_ROCK_RATIO: float | None = None


def rock_world(h: float, y: float) -> tuple[WorldConfig, float, float]:
    """A flat world with one placed rock of visible height ≈ h centred at (x, y): (config, x, the
    rock's largest horizontal radius)."""
    global _ROCK_RATIO

    def cfg(height: float, width: float, x: float) -> WorldConfig:
        return WorldConfig.model_validate(dict(
            seed=1, gravity=MARS_GRAVITY, friction=1.0, clear=[],
            ground=dict(size=[20, 20], relief_m=0.0, coarse_cell_m=5.0, fine_margin_m=1.0),
            rock_field=dict(size=[4, 4], rocks=[], ring=dict(count=0), overhangs=dict(count=0), bury=BURY,
                            placed=[dict(name="rock", center=[x, y], width_m=width, height_m=height,
                                         roughness=0.0)])))
    if _ROCK_RATIO is None:   # visible height / height_m: an icosphere's top is not quite its radius
        _ROCK_RATIO = float(build_meshes(cfg(1.0, 2.5, 0.0))[1].vertices[:, 2].max())
    height, width = h / _ROCK_RATIO, 2.5 * h
    x = 0.285 + 0.1 + 1.25 * h                     # the rock's bulge 0.1 m ahead of the front wheels
    rock = build_meshes(cfg(height, width, x))[1]
    return cfg(height, width, x), x, float(np.hypot(rock.vertices[:, 0] - x, rock.vertices[:, 1] - y).max())


def rock_trial(h: float, y: float, v: float, folder: Path, detector: str) -> Trial:
    cfg, x, radius = rock_world(h, y)
    urdf = terrain.terrain_urdf(cfg, folder)       # as the simulator builds a world file's terrain
    physics = RoverPhysics(terrain_urdf=urdf, gravity=cfg.gravity, friction=cfg.friction, detector=detector)
    physics.reset_pose(0.0, 0.0, 0.0)
    past = x + radius + G.l2 + R + 0.02            # base_link's x once the rear wheels are clear of it
    trial = drive(physics, v, progress=lambda p: float(p.ground_truth().position[0]),
                  done=lambda p: p.ground_truth().position[0] > past, normal=lambda p: np.array([0.0, 0.0, 1.0]),
                  max_s=past / v * 2.5 + 5, obstacle="rock")
    height = float(build_meshes(cfg)[1].vertices[:, 2].max())
    end = physics.ground_truth()
    lift = float(trial.extra["lift"][:3].max() if y > 0 else trial.extra["lift"].max())   # WHEELS: left side first
    trial.extra.update(height=height, lift=lift, dy=float(end.position[1]), yaw=math.degrees(end.yaw))
    if trial.result == "over" and y > 0 and lift < height / 2:
        trial.result = "around"    # past it, but pushed off it: the wheels did not go over
    return trial


def _rotation(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) if axis == "x" else np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def ramp_trial(deg: float, v: float, folder: Path, detector: str) -> Trial:
    """Up a ramp of ``deg`` rising from flat ground at x = toe."""
    th, toe, run_x = math.radians(deg), 0.4, 2.4
    t = math.tan(th)
    bottom = -0.1 - 0.2 * t
    wedge = prism([(toe - 0.2, -0.2 * t), (toe - 0.2, bottom), (toe + run_x, bottom), (toe + run_x, run_x * t)],
                  -1.5, 1.5)
    physics = course({"ground": grid(-2.0, 4.0, -1.5, 1.5), "ramp": wedge}, folder, detector)
    physics.reset_pose(0.0, 0.0, 0.0)
    along = np.array([math.cos(th), 0.0, math.sin(th)])
    slope_normal = np.array([-math.sin(th), 0.0, math.cos(th)])

    def normal(p):
        return slope_normal if p.ground_truth().position[0] > toe else np.array([0.0, 0.0, 1.0])

    def progress(p):   # along the ground, then along the slope
        d = p.ground_truth().position - (toe, 0.0, R)
        return float(d @ along) if d[0] > 0 else float(d[0])
    trial = drive(physics, v, progress=progress, normal=normal, max_s=(0.4 + 1.2) / v * 3 + 5, obstacle="ramp",
                  done=lambda p: progress(p) > 1.0 and float(wheel_centres(p)[:, 0].min()) > toe + 0.05)
    return trial


def plane_trial(deg: float, v: float, heading: str, folder: Path, detector: str, distance: float = 1.0) -> Trial:
    """From rest on a plane of slope ``deg``: ``up`` it (the plane rising ahead), or ``across`` it
    along its contour (rising to the left). Progress is along the plane's x; ``slide`` is the
    downhill drift per metre of it (across) and ``yaw`` the heading at the end."""
    th = math.radians(deg)
    rot = _rotation("x", th) if heading == "across" else _rotation("y", -th)
    gv, gt = grid(-1.5, 3.0, -1.5, 1.5)
    physics = course({"ground": (gv @ rot.T, gt)}, folder, detector)
    physics.reset_pose(0.0, 0.0, 0.0)
    spin = (th, 0.0, 0.0) if heading == "across" else (0.0, -th, 0.0)
    physics.rover.getRootJoint().setPositions(np.array([*spin, *(rot @ (0.0, 0.0, R + 0.002))]))
    normal, forward = rot @ (0.0, 0.0, 1.0), rot @ (1.0, 0.0, 0.0)
    downhill = rot @ (0.0, -1.0, 0.0) if heading == "across" else -forward
    start = physics.ground_truth().position.copy()

    def progress(p):
        return float((p.ground_truth().position - start) @ forward)
    trial = drive(physics, v, progress=progress, done=lambda p: progress(p) > distance, normal=lambda p: normal,
                  max_s=distance / v * 2.5 + 5, settle_s=1.0)
    end = physics.ground_truth()
    trial.extra["slide"] = float((end.position - start) @ downhill) / max(progress(physics), 1e-6)
    trial.extra["yaw"] = math.degrees(end.yaw)
    if trial.result == "over" and heading == "across":
        trial.result = "holds" if abs(trial.extra["slide"]) < 0.1 else "slides"
    return trial


def clearances(detector: str) -> dict[str, float]:
    """At rest on flat ground: base_link's height and the lowest point of each body link's box."""
    physics = RoverPhysics(gravity=MARS_GRAVITY, friction=1.0, detector=detector)
    physics.run(1.0)
    out = {"base_link (axle height)": float(physics.ground_truth().position[2])}
    wheels = {j.getChildBodyNode().getName() for j in physics.wheels}
    for b in range(physics.rover.getNumBodyNodes()):
        body = physics.rover.getBodyNode(b)
        if body.getName() in wheels:
            continue
        for i in range(body.getNumShapeNodes()):
            node = body.getShapeNode(i)
            if node.getCollisionAspect() is None or node.getShape().getType() != "BoxShape":
                continue
            half = np.asarray(node.getShape().getSize()) / 2
            T = np.asarray(node.getWorldTransform().matrix())
            corners = np.array([(sx, sy, sz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
            out[f"{body.getName()} bottom"] = float((corners @ T[:3, :3].T + T[:3, 3])[:, 2].min())
    return out


# -- the tables ---------------------------------------------------------------------------------

HEAD = f"{'result':<12}{'time s':>7}{'speed%':>7}{'tilt°':>7}  body contacts"


def largest_reliable(rows: list[tuple[float, list[Trial]]], ok=lambda t: t.ok) -> float | None:
    """The largest value below which (and at which) every trial succeeded."""
    best = None
    for value, trials in sorted(rows, key=lambda r: r[0]):
        if not all(ok(t) for t in trials):
            break
        best = value
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smoke run: fewer heights and slopes, 0.2 m/s only")
    ap.add_argument("--detector", choices=("ode", "bullet", "fcl"), default="ode",
                    help="DART's contact backend (the simulator's default: ode)")
    a = ap.parse_args()
    speeds = SPEEDS[:1] if a.quick else SPEEDS
    steps = (0.02, 0.04, 0.05, 0.10, 0.25) if a.quick else \
        (0.02, 0.03, 0.04, 0.045, 0.05, 0.055, 0.06, 0.08, 0.10, 0.125, 0.15, 0.20, 0.25)
    yaws = (0.0,) if a.quick else (0.0, 15.0)
    rocks = (0.05, 0.10, 0.20) if a.quick else (0.03, 0.05, 0.075, 0.10, 0.125, 0.15, 0.20, 0.25)
    slopes = (10, 25, 40) if a.quick else (5, 10, 15, 20, 25, 30, 35, 40, 45)
    wall0 = time.perf_counter()
    tmp = tempfile.TemporaryDirectory(prefix="climb-")
    folder = Path(tmp.name)
    n = 0

    def where() -> Path:
        nonlocal n
        n += 1
        return folder / f"course{n}"

    print(f"rover climbing in DART: rover.urdf ({G.wheel_radius * 100:.1f} cm wheels), {a.detector} contacts, "
          f"gravity {-MARS_GRAVITY[2]} m/s², μ 1, 1 ms steps{'  (--quick)' if a.quick else ''}\n")
    clear = clearances(a.detector)
    print("at rest on flat ground (m above the ground)")
    for name, z in clear.items():
        print(f"  {name:<28}{z:7.3f}")
    belly = min(z for k, z in clear.items() if k.endswith("bottom"))
    print("  (the bogies and steering brackets have no collision geometry in rover.urdf: only the wheels, "
          "base_link, solar_panel and sensor_mount touch anything)\n", flush=True)

    print("1. vertical step of height h (a box across the track)")
    print(f"{'h m':>6}{'v m/s':>7}{'yaw°':>6}  {HEAD}")
    step_rows = []
    for h in steps:
        trials = []
        for v in speeds:
            for yaw in yaws:
                t = step_trial(h, v, yaw, where(), a.detector)
                trials.append(t)
                print(f"{h:6.3f}{v:7.2f}{yaw:6.0f}  {t.cells()}", flush=True)
        step_rows.append((h, trials))

    print("\n2. mars_world rock of visible height h (a dome 2h across), straddled (centre line) and under "
          "the left wheels")
    print(f"{'h m':>6}{'where':>10}{'v m/s':>7}  {HEAD}  wheel lift m, y m and yaw° at the end")
    straddle_rows, side_rows = [], []
    for h in rocks:
        for label, y, rows in (("straddle", 0.0, straddle_rows), ("left", G.l3 / 2, side_rows)):
            trials = []
            for v in speeds:
                t = rock_trial(h, y, v, where(), a.detector)
                trials.append(t)
                print(f"{t.extra['height']:6.3f}{label:>10}{v:7.2f}  {t.cells()}  {t.extra['lift']:.3f}, "
                      f"{t.extra['dy']:.3f}, {t.extra['yaw']:.1f}", flush=True)
            rows.append((h, trials))

    def slope_sweep(trial, extra=lambda t: "") -> list:
        rows = []
        for deg in slopes:
            trials = []
            for v in speeds:
                t = trial(deg, v)
                trials.append(t)
                print(f"{deg:6.0f}{v:7.2f}  {t.cells()}{extra(t)}", flush=True)
            rows.append((deg, trials))
        return rows

    print("\n3a. up a ramp of slope θ from flat ground")
    print(f"{'θ°':>6}{'v m/s':>7}  {HEAD}")
    up_rows = slope_sweep(lambda deg, v: ramp_trial(deg, v, where(), a.detector))

    print("\n3b. up a slope θ from rest on it, 1 m")
    print(f"{'θ°':>6}{'v m/s':>7}  {HEAD}")
    on_rows = slope_sweep(lambda deg, v: plane_trial(deg, v, "up", where(), a.detector))

    print("\n3c. across a side slope θ (along its contour, uphill on the left), from rest on it, 1 m")
    print(f"{'θ°':>6}{'v m/s':>7}  {HEAD}  slide down m/m, yaw° at the end")
    across_rows = slope_sweep(lambda deg, v: plane_trial(deg, v, "across", where(), a.detector),
                              lambda t: f"  {t.extra['slide']:.3f}, {t.extra['yaw']:.1f}")

    def fmt(value, unit: str, tried) -> str:
        if value is None:
            return f"none of those tried (smallest {min(tried):g} {unit})"
        return f"{value:g} {unit}" + (" (the largest tried)" if value == max(tried) else "")

    no_body = lambda t: t.ok and not t.body  # noqa: E731
    print(f"\nsummary ({a.detector} contacts, every trial at {', '.join(f'{v:g}' for v in speeds)} m/s"
          f"{' and ' + ', '.join(f'{y:g}°' for y in yaws) + ' approach' if len(yaws) > 1 else ''}):")
    print(f"  belly clearance at rest (base_link's box bottom): {clear['base_link bottom']:.3f} m; lowest body "
          f"point {belly:.3f} m")
    print(f"  largest vertical step climbed reliably: {fmt(largest_reliable(step_rows), 'm', steps)}")
    print(f"  largest rock straddled without touching the body: "
          f"{fmt(largest_reliable(straddle_rows, no_body), 'm', rocks)}; got past: "
          f"{fmt(largest_reliable(straddle_rows), 'm', rocks)}")
    print(f"  largest rock under one side's wheels: {fmt(largest_reliable(side_rows), 'm', rocks)}"
          f" (without a body contact: {fmt(largest_reliable(side_rows, no_body), 'm', rocks)})")
    print(f"  steepest ramp climbed from flat ground: {fmt(largest_reliable(up_rows), '°', slopes)}; "
          f"up a slope from rest on it: {fmt(largest_reliable(on_rows), '°', slopes)}")
    print(f"  steepest side slope crossed without tipping: "
          f"{fmt(largest_reliable(across_rows, lambda t: t.result in ('holds', 'slides')), '°', slopes)}; "
          f"holding its line (under 0.1 m slide per m): {fmt(largest_reliable(across_rows), '°', slopes)}")
    print(f"\n{time.perf_counter() - wall0:.0f} s of wall time")
    tmp.cleanup()


if __name__ == "__main__":
    main()
