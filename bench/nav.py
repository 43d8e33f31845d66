"""Autonomous navigation benchmark: start–goal pairs over the three seeded navigation worlds of rising
rock density, driven headless in lockstep by launch/navigate.yaml (or --launch), scored on the
ground truth afterwards.

    .venv/bin/python bench/nav.py                    # 3 worlds × 10 legs, goals 15–30 m apart (~1.5 h here)
    .venv/bin/python bench/nav.py --hi 20 --speed 0.25   # goals 15–20 m apart at 0.25 m/s (~50 min here)
    .venv/bin/python bench/nav.py --quick            # 3 worlds × 2 legs
    .venv/bin/python bench/nav.py --worlds dense --legs 4 --seed 3

Each world is one run: the rover starts at the origin and drives its legs one after another, each
goal a waypoint where the straight line from the leg's start passes a rock too tall to climb (so
the leg needs a detour) and that the true world can reach at the rover's clearance. A leg's start
is where the previous one truly ended. Per leg: the outcome, body collisions, time, the path
driven, its ratio to the shortest collision-free path between the same true start and end on the true world at
the same clearance (A* on the rock outlines and slopes from the meshes, inflated by the rover's
radius, smoothed),
the arrival error (the SLAM's estimate against the truth when the goal ended), the least clearance
to a rock along the way, and the mean speed against the commanded one: over the goal's whole time,
and over its time in the phase "driving" (without the turns on the spot, recoveries and waits).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
import zlib
from pathlib import Path

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[1]
WORLDS = {"sparse": "nav_sparse.yaml", "moderate": "nav_moderate.yaml", "dense": "nav_dense.yaml"}
AREA = 27.0              # legs stay within ±AREA m (the fields are 60 × 60 m)
RES = 0.1


def world_path(name: str) -> Path:
    return ROOT / "plugins" / "mars_world" / "worlds" / WORLDS[name]


class TrueWorld:
    """The world's drivable space at the rover's clearance, from its meshes (scoring only)."""

    def __init__(self, path: Path):
        from sojourn.plugins.hazard_map.grid import CostConfig
        from sojourn.plugins.mars_world import load_world
        from sojourn.plugins.mars_world.truth import WorldTruth
        self.cfg = load_world(path)
        self.costs = CostConfig()
        self.truth = WorldTruth(self.cfg)
        half = AREA + 3
        self.origin = (-half, -half)
        blocked = self.truth.obstacle_grid(self.origin, (2 * half, 2 * half), RES, self.costs.max_height_m,
                                           self.costs.max_slope_deg)
        self.clear = ndimage.distance_transform_edt(~blocked) * RES
        self.free = self.clear > self.costs.robot_radius_m
        self.cost = np.where(self.free, 1.0, np.inf).astype(np.float32)

    def cell(self, xy) -> tuple[int, int]:
        return int((xy[1] - self.origin[1]) / RES), int((xy[0] - self.origin[0]) / RES)

    def shortest(self, a, b) -> float:
        """Length of the shortest path at the rover's clearance (smoothed A*), inf if none."""
        from sojourn.plugins.planner import smooth as smoothing
        from sojourn.plugins.planner.search import astar
        result = astar(self.cost, self.cell(a), self.cell(b))
        if not result.found:
            return math.inf
        points = smoothing.smooth(result.cells, self.cost, 0.0)
        return float(np.hypot(*np.diff(points, axis=0).T).sum() * RES)

    def legs(self, n: int, rng: np.random.Generator, lo: float = 15.0, hi: float = 30.0,
             min_detour_m: float = 0.0) -> list[tuple]:
        """``n`` chained goals from the origin: each lo–hi m from the last, clear of rocks by the
        rover's radius + 0.3 m, its straight line blocked by a rock, reachable on the true world
        by a path at least ``min_detour_m`` longer than the straight line."""
        here, out = (0.0, 0.0), []
        margin = self.costs.robot_radius_m + 0.3
        for _ in range(n):
            for _ in range(2000):
                d, a = rng.uniform(lo, hi), rng.uniform(-math.pi, math.pi)
                goal = (here[0] + d * math.cos(a), here[1] + d * math.sin(a))
                if max(abs(goal[0]), abs(goal[1])) > AREA:
                    continue
                r, c = self.cell(goal)
                # Clear of every rock, even those low enough to climb: the rover must stand there.
                if self.clear[r, c] < margin or self.truth.clearance_at(goal, 0.0) < margin:
                    continue
                if not self.truth.segment_blocked(here, goal, self.costs.robot_radius_m, self.costs.max_height_m):
                    continue
                shortest = self.shortest(here, goal)
                if not (math.isfinite(shortest) and shortest >= d + min_detour_m):
                    continue
                out.append((round(goal[0], 2), round(goal[1], 2), round(a, 3)))
                here = goal
                break
            else:
                raise RuntimeError("no goal found for a leg: the world is too full")
        return out


def drive(launch: Path, world: Path, legs: list[tuple], out: Path, speed: float, port: int = 7447) -> tuple[float, str]:
    waypoints = "[" + ", ".join(f"{{x: {x}, y: {y}, yaw: {yaw}}}" for x, y, yaw in legs) + "]"
    cmd = [sys.executable, "-m", "sojourn.core.cli", "launch", str(launch), "--for", "7200",
           "--arg", f"world={world}", "--arg", f"out={out}", "--arg", f"maps={out.parent / (out.stem + '_slam')}",
           "--arg", f"waypoints={waypoints}", "--arg", "exit_after_waypoints=true", "--arg", f"speed={speed}", "--arg", f"port={port}"]
    t = time.monotonic()
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    (out.parent / (out.stem + ".log")).write_text(proc.stdout)
    return time.monotonic() - t, proc.stdout


def score(name: str, world: TrueWorld, rec: Path, speed: float, picture: Path | None) -> list[dict]:
    from sojourn.plugins.navigator.report import NavRun
    run = NavRun.read(rec)
    results = run.goals()
    world_from_map = run.map_from_world.inverse()
    rows = []
    for r in results:
        inside = (run.truth.stamps >= r.start_ns) & (run.truth.stamps <= r.end_ns)
        driven = world_from_map.apply(run.truth.positions[inside])[:, :2]
        if len(driven) == 0:      # ended before a pose was recorded in it: where the rover stood
            at = np.array([min(max(r.start_ns, int(run.truth.stamps[0])), int(run.truth.stamps[-1]))])
            driven = world_from_map.apply(run.truth.at(at).positions)[:, :2]
        # The shortest clear path between where the rover truly started and truly stopped: the
        # path's efficiency, apart from where the estimate put the goal (the arrival error).
        shortest = world.shortest(tuple(driven[0]), tuple(driven[-1])) if len(driven) > 1 else 0.0
        clearance = float(np.min(world.truth.clearance_at(driven[::10], world.costs.max_height_m)))
        rows.append({"world": name, "goal": r.goal_id, "outcome": r.state, "collisions": r.collisions,
                     "time_s": r.time_s, "path_m": r.path_m, "shortest_m": shortest,
                     "ratio": r.path_m / shortest if r.state == "succeeded" and shortest > 1.0 else math.nan,
                     "arrival_m": r.arrival_error_m, "miss_m": r.miss_m, "clearance_m": clearance,
                     "speed_ratio": r.mean_speed / speed, "driving_ratio": r.driving_speed / speed,
                     "recoveries": r.recoveries, "reason": r.reason})
    if picture is not None:
        run.plot(picture, world=str(world_path(name)), results=results)
    return rows


def table(rows: list[dict]) -> str:
    head = ("| world | goal | outcome | collisions | time [s] | path [m] | shortest [m] | ratio | arrival error [m] | "
            "truth to goal [m] | least clearance [m] | speed / commanded | while driving | recoveries |\n"
            "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    lines = [head] + [f"| {r['world']} | {r['goal']} | {r['outcome']} | {r['collisions']} | {r['time_s']:.0f} | "
                      f"{r['path_m']:.1f} | {r['shortest_m']:.1f} | {r['ratio']:.2f} | {r['arrival_m']:.3f} | "
                      f"{r['miss_m']:.2f} | {r['clearance_m']:.2f} | {r['speed_ratio']:.2f} | {r['driving_ratio']:.2f} | "
                      f"{r['recoveries']} |"
                      for r in rows]
    return "\n".join(lines)


def summary(rows: list[dict], densities: dict[str, float]) -> str:
    lines = ["| world | k | legs | success | collisions | median ratio | arrival error mean / max [m] | "
             "least clearance [m] | speed / commanded (reached) | while driving |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name in dict.fromkeys(r["world"] for r in rows):
        rs = [r for r in rows if r["world"] == name]
        ok = [r for r in rs if r["outcome"] == "succeeded"]
        arr = np.array([r["arrival_m"] for r in rs])
        lines.append(f"| {name} | {densities[name]:.2f} | {len(rs)} | {len(ok)}/{len(rs)} | "
                     f"{sum(r['collisions'] for r in rs)} | {np.nanmedian([r['ratio'] for r in ok]) if ok else math.nan:.2f} | "
                     f"{np.nanmean(arr):.3f} / {np.nanmax(arr):.3f} | {min(r['clearance_m'] for r in rs):.2f} | "
                     f"{np.mean([r['speed_ratio'] for r in ok]) if ok else math.nan:.2f} | "
                     f"{np.mean([r['driving_ratio'] for r in ok]) if ok else math.nan:.2f} |")
    return "\n".join(lines)


def goal_stream(world: str) -> int:
    """The world's own random stream of goals, so a world gets the same legs whichever others are
    driven with it (the three navigation worlds keep the legs of the first full run, 2026-12-17)."""
    return {"dense": 0, "moderate": 1, "sparse": 2}.get(world, zlib.crc32(world.encode()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", default="sparse,moderate,dense")
    ap.add_argument("--legs", type=int, default=10, help="start–goal pairs per world")
    ap.add_argument("--lo", type=float, default=15.0, help="least distance of a leg's goal, m")
    ap.add_argument("--hi", type=float, default=30.0, help="largest distance of a leg's goal, m")
    ap.add_argument("--quick", action="store_true", help="2 legs per world")
    ap.add_argument("--seed", type=int, default=1, help="seed of the goals")
    ap.add_argument("--speed", type=float, default=0.2, help="commanded cruise speed, m/s")
    ap.add_argument("--launch", default=str(ROOT / "launch" / "navigate.yaml"))
    ap.add_argument("--out", default=str(ROOT / "runs" / "bench_nav"))
    ap.add_argument("--port", type=int, default=7447, help="the bus's port (another lets it run beside a run on 7447)")
    ap.add_argument("--pictures", default="", help="folder for a picture per world (e.g. docs/images/navigation)")
    ap.add_argument("--score-only", action="store_true", help="score the recordings already in --out, drive nothing")
    a = ap.parse_args()
    legs_n = 2 if a.quick else a.legs
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, densities = [], {}
    for name in a.worlds.split(","):
        world = TrueWorld(world_path(name))
        sf = world.cfg.rock_field.size_frequency
        densities[name] = sf.k if sf is not None else math.nan
        legs = world.legs(legs_n, np.random.default_rng([a.seed, goal_stream(name)]), a.lo, a.hi)
        print(f"{name}: k = {densities[name]:.2f}, legs {legs}", flush=True)
        rec = out / f"{name}.mcap"
        wall = math.nan if a.score_only else drive(Path(a.launch), world_path(name), legs, rec, a.speed, a.port)[0]
        picture = Path(a.pictures) / f"bench_{name}.png" if a.pictures else None
        got = score(name, world, rec, a.speed, picture)
        sim_s = sum(r["time_s"] for r in got)
        pace = "" if a.score_only else f" in {wall:.0f} s wall ({sim_s / wall:.2f}× real time with start-up)"
        print(f"{name}: {len(got)} legs scored, {sim_s:.0f} s driven{pace}", flush=True)
        rows += got
    print()
    print(table(rows))
    print()
    print(summary(rows, densities))
    fails = [r for r in rows if r["outcome"] != "succeeded"]
    for r in fails:
        print(f"  {r['world']} {r['goal']}: {r['outcome']}: {r['reason']}")


if __name__ == "__main__":
    main()
