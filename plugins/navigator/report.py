"""Scoring a navigation run from its recording: a line per goal and a picture. This is the one place
that reads the simulator's ground truth, after the fact, to judge what the navigation did on its
own estimate.

    run = NavRun.read("runs/demo/nav/navigate.mcap")
    for g in run.goals():                       # GoalResult per goal, in order
        print(g.line())
    run.plot("runs/demo/nav/navigation.png", world="plugins/mars_world/worlds/nav_moderate.yaml")

Frames: the navigation works in ``map`` (the SLAM's, which starts where the rover first stands);
the truth is in ``world``. The two are tied by the rover's pose at the SLAM's first pose, where
map → base_link is the SLAM's first estimate and world → base_link the truth of the same stamp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sojourn.core.transforms import RigidTransform
from sojourn.plugins.evaluator.trajectory import Trajectory


@dataclass
class GoalResult:
    goal_id: str
    goal: tuple[float, float, float]        # map x, y, yaw
    state: str
    reason: str
    start_ns: int
    end_ns: int
    path_m: float = 0.0                     # driven (truth)
    arrival_error_m: float = math.nan      # |estimate - truth| at the end
    miss_m: float = math.nan                # truth's distance from the goal at the end
    collisions: int = 0                     # body contact episodes (the chassis on a rock or the ground)
    recoveries: int = 0
    driving_s: float = 0.0                  # time in the phase "driving" (not turning on the spot, recovering, ...)

    @property
    def time_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def mean_speed(self) -> float:
        return self.path_m / self.time_s if self.time_s > 0 else 0.0

    @property
    def driving_speed(self) -> float:
        """The path over the time spent driving: the speed along the plan, without the turns on the
        spot (which move the rover's centre by little), the recoveries and the waits."""
        return self.path_m / self.driving_s if self.driving_s > 0 else 0.0

    def line(self) -> str:
        return (f"| {self.goal_id} | ({self.goal[0]:.1f}, {self.goal[1]:.1f}) | {self.state} | {self.time_s:.1f} s | "
                f"{self.path_m:.1f} m | {self.arrival_error_m:.3f} m | {self.miss_m:.2f} m | {self.collisions} | "
                f"{self.recoveries} | {self.reason} |")


HEADER = ("| goal | where (map) | outcome | time | path driven | arrival error (estimate vs truth) | "
          "truth to goal | collisions | recoveries | reason |\n|---|---|---|---:|---:|---:|---:|---:|---:|---|")


@dataclass
class NavRun:
    """What a navigation recording holds, in the map frame."""

    statuses: list = field(default_factory=list)
    truth: Trajectory | None = None                 # base_link in map, from the ground truth
    estimate: Trajectory | None = None              # the SLAM's pose
    plans: list = field(default_factory=list)       # (stamp, goal_id, (M, 2))
    collisions: list = field(default_factory=list)  # (stamp, link, obstacle, kind, map xy), one per episode
    costmap: object = None                          # the last OccupancyGrid
    map_from_world: RigidTransform = field(default_factory=RigidTransform.identity)

    @classmethod
    def read(cls, path: str | Path, namespace: str = "rover") -> "NavRun":
        from sojourn.core.recording import read_messages
        ns = namespace.strip("/")
        run = cls()
        truth, est, raw_collisions = [], [], []
        plan_results = []
        for key, _type, _t, msg in read_messages(path, [f"{ns}/nav/status", f"{ns}/ground_truth", f"{ns}/slam/pose",
                                                        f"{ns}/plan_result", f"{ns}/collisions", f"{ns}/costmap"]):
            tail = key[len(ns) + 1:]
            if tail == "nav/status":
                run.statuses.append(msg)
            elif tail == "ground_truth":
                p = msg.pose.pose
                truth.append((msg.header.stamp, p.position.x, p.position.y, p.position.z,
                              p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w))
            elif tail == "slam/pose":
                p = msg.pose.pose
                est.append((msg.header.stamp, p.position.x, p.position.y, p.orientation.yaw()))
            elif tail == "plan_result" and msg.ok:
                plan_results.append((msg.header.stamp, msg.goal_id,
                                     np.array([[q.pose.position.x, q.pose.position.y] for q in msg.path.poses])))
            elif tail == "collisions":
                raw_collisions.append(msg)
            elif tail == "costmap":
                run.costmap = msg
        if not truth or not est:
            raise ValueError(f"{path}: a navigation recording needs {ns}/ground_truth and {ns}/slam/pose")
        t = np.array(truth)
        world = Trajectory.from_arrays(t[:, 0], t[:, 1:4], t[:, 4:8], frame="world", name="ground truth")
        e = np.array(est)
        run.estimate = Trajectory.from_planar(e[:, 0], e[:, 1:4], frame="map", name="SLAM estimate")
        # Tie map to world at the SLAM's first pose (planar: the map has no roll or pitch).
        t0 = int(run.estimate.stamps[0])
        w0 = world.at(np.array([max(t0, int(world.stamps[0]))]))
        world_base = RigidTransform.from_xyz_yaw(*w0.positions[0][:2], 0.0, float(w0.yaw[0]))
        map_base = RigidTransform.from_pose2d(*e[0, 1:4])
        world_from_map = world_base @ map_base.inverse()
        run.map_from_world = world_from_map.inverse()
        run.truth = world.transformed(run.map_from_world, frame="map")
        run.plans = plan_results
        for c in raw_collisions:
            xy = run.map_from_world.apply(np.array([[c.position.x, c.position.y, c.position.z]]))[0, :2]
            if c.first:               # one per contact episode; its repeats while it lasts are not new ones
                run.collisions.append((c.header.stamp, c.link, c.obstacle, c.kind, xy))
        return run

    def goals(self) -> list[GoalResult]:
        """One result per goal that ended, in order of arrival."""
        started: dict[str, int] = {}
        driving: dict[str, float] = {}
        out: list[GoalResult] = []
        previous = None
        for st in self.statuses:
            if st.goal_id and st.goal_id not in started:
                started[st.goal_id] = st.header.stamp
            if previous is not None and previous.state == "active" and previous.phase == "driving":
                driving[previous.goal_id] = (driving.get(previous.goal_id, 0.0)
                                             + (st.header.stamp - previous.header.stamp) / 1e9)
            previous = st
            if st.state in ("succeeded", "failed", "cancelled") and st.goal_id not in {g.goal_id for g in out}:
                g = st.goal.pose
                out.append(GoalResult(st.goal_id, (g.position.x, g.position.y, g.orientation.yaw()), st.state,
                                      st.reason, started[st.goal_id], st.header.stamp, recoveries=st.recoveries,
                                      driving_s=driving.get(st.goal_id, 0.0)))
        for r in out:
            self._score(r)
        return out

    def _score(self, r: GoalResult) -> None:
        tr = self.truth
        inside = (tr.stamps >= r.start_ns) & (tr.stamps <= r.end_ns)
        if inside.sum() >= 2:
            r.path_m = float(np.hypot(*np.diff(tr.positions[inside, :2], axis=0).T).sum())
        end = np.array([min(max(r.end_ns, int(tr.stamps[0])), int(tr.stamps[-1]))])
        truth_end = tr.at(end).positions[0, :2]
        est = self.estimate
        # A run that exits as its last goal succeeds records no estimate after that instant: score
        # the last one then, against the truth of its own stamp (the rover is stopping, < 1 s).
        at = end if end[0] <= est.stamps[-1] else np.array([int(est.stamps[-1])])
        if est.stamps[0] <= at[0] and end[0] - at[0] <= 1_000_000_000:
            truth_at = tr.at(np.array([min(int(at[0]), int(tr.stamps[-1]))])).positions[0, :2]
            r.arrival_error_m = float(np.hypot(*(est.at(at).positions[0, :2] - truth_at)))
        r.miss_m = float(math.hypot(r.goal[0] - truth_end[0], r.goal[1] - truth_end[1]))
        r.collisions = sum(1 for s, _, _, kind, _ in self.collisions if kind == "body" and r.start_ns <= s <= r.end_ns)

    def report(self, results: list[GoalResult] | None = None) -> str:
        results = self.goals() if results is None else results
        lines = [HEADER] + [g.line() for g in results]
        ok = sum(g.state == "succeeded" for g in results)
        lines.append(f"\n{ok} of {len(results)} goals reached; {sum(g.collisions for g in results)} collisions.")
        return "\n".join(lines) + "\n"

    def plot(self, out: str | Path, world: str | None = None, results: list[GoalResult] | None = None) -> Path:
        """Top view in map: the last cost map (lethal, inscribed, inflated), the world's rocks (truth,
        outlined), every plan (faint) and the last of each goal, the driven path (truth) and the
        estimate, the goals with their outcome, and any collision."""
        from sojourn.plugins.evaluator.plot import _pyplot, _save
        from sojourn.plugins.navigation.costmap import GridGeometry
        plt = _pyplot()
        results = self.goals() if results is None else results
        fig, ax = plt.subplots(figsize=(10, 9), dpi=110)
        if self.costmap is not None:
            g = GridGeometry.from_info(self.costmap.info)
            data = self.costmap.data.astype(float)
            img = np.ma.masked_where(data < 1, data)
            ax.imshow(img, origin="lower", cmap="YlOrRd", vmin=0, vmax=100, alpha=0.8, interpolation="nearest",
                      extent=(g.origin_x, g.origin_x + g.width * g.resolution, g.origin_y,
                              g.origin_y + g.height * g.resolution))
        if world:
            from sojourn.plugins.mars_world import build_meshes, load_world
            for mesh in build_meshes(load_world(world)):
                if mesh.name == "ground":
                    continue
                xy = self.map_from_world.apply(mesh.vertices)[:, :2]
                c = xy.mean(axis=0)
                r = np.hypot(*(xy - c).T).max()
                ax.add_patch(plt.Circle(c, r, fill=False, color="saddlebrown", lw=0.6))
        for _, _, path in self.plans[::5]:
            ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=0.4, alpha=0.3)
        last: dict[str, np.ndarray] = {}
        for _, gid, path in self.plans:
            last.setdefault(gid, path)        # the first plan of each goal: what it set out to drive
        for i, path in enumerate(last.values()):
            ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=1.0, ls=":", label="first plan" if i == 0 else None)
        ax.plot(self.truth.positions[:, 0], self.truth.positions[:, 1], color="black", lw=1.5, label="driven (truth)")
        ax.plot(self.estimate.positions[:, 0], self.estimate.positions[:, 1], color="tab:green", lw=1.0, ls="--",
                label="SLAM estimate")
        for r in results:
            colour = {"succeeded": "tab:green", "failed": "tab:red"}.get(r.state, "tab:gray")
            ax.plot(*r.goal[:2], marker="*", ms=16, color=colour, mec="black")
            ax.annotate(f"{r.goal_id}: {r.state}", r.goal[:2], textcoords="offset points", xytext=(8, 8), fontsize=9)
        body = [c for c in self.collisions if c[3] == "body"]
        if body:
            xy = np.array([c[4] for c in body])
            ax.plot(xy[:, 0], xy[:, 1], "x", color="red", ms=10, mew=2, label=f"collisions ({len(body)})")
        pts = np.vstack([self.truth.positions[:, :2], [r.goal[:2] for r in results] or np.zeros((0, 2))])
        lo, hi = pts.min(axis=0) - 3, pts.max(axis=0) + 3
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x (map) [m]")
        ax.set_ylabel("y (map) [m]")
        ok = sum(r.state == "succeeded" for r in results)
        ax.set_title(f"Autonomous navigation: {ok}/{len(results)} goals reached, {len(body)} collisions "
                     "(cost map: yellow→red, rocks: brown outlines)")
        ax.legend(loc="best", fontsize=8)
        return _save(fig, out)
