"""Global planner: a path from the rover's estimated pose to the goal over the hazard map's cost map.

The rover turns on the spot (Table 6.1's IN_PLACE) and drives arcs down to a 0.24 m radius, so it
can follow any polyline that keeps its footprint clear: a grid search for the cheapest such path
(A* over 8-connected cells, ``search``) and line-of-sight smoothing (``smooth``) are enough, where
a car would need a kinematic search (hybrid A*). The footprint is in the costs already (the hazard
map inflates by the radius the rover sweeps turning in place), so the search plans for a point.

It plans for the navigator's active PlanRequest: at once when the request comes, every
``1 / replan_hz`` of the run's clock, at once when a new cost map puts a lethal or inscribed cell
on the current plan (a new hazard blocks it), and when the rover strays more than ``stray_m`` from
it. Each plan goes out as a PlanResult (with why there is none, if so) and, for viewers, as a Path
on ``plan``. Cells outside the cost map's window count as unknown, so a goal beyond it is planned
towards through unknown ground and replanned as the map grows.
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Input, Output, Plugin
from sojourn.core.tf_buffer import TransformError
from sojourn.plugins.navigation import PlanRequest, PlanResult
from sojourn.plugins.navigation.costmap import INSCRIBED, MAX_TRAVERSABLE, UNKNOWN, GridGeometry, from_occupancy
from sojourn.plugins.navigation.pose import EstimatedPose
from sojourn.plugins.planner.search import astar
from sojourn.plugins.planner import smooth as smoothing
from sojourn.schemas import Header, OccupancyGrid, Path

__all__ = ["Planner", "PlanGrid", "plan_path"]


class PlanGrid:
    """The search's view of a cost map: a cost per metre for each cell (≥ 1, inf impassable) over a
    geometry that may extend the map's window with unknown cells."""

    def __init__(self, costs: np.ndarray, geometry: GridGeometry, cost_weight: float, unknown_cost: float):
        self.geometry, self.raw = geometry, costs
        weight = np.where(costs == UNKNOWN, unknown_cost, 1.0 + cost_weight * costs.astype(np.float32) / MAX_TRAVERSABLE)
        self.cost = np.where(costs >= INSCRIBED, np.inf, weight).astype(np.float32)

    @classmethod
    def covering(cls, costs: np.ndarray, geometry: GridGeometry, points, margin_m: float,
                 cost_weight: float, unknown_cost: float) -> "PlanGrid":
        """The cost map extended with unknown cells to hold every point of ``points`` with a margin."""
        g = geometry
        xs, ys = [p[0] for p in points], [p[1] for p in points]
        res = g.resolution
        x0 = min(g.origin_x, math.floor((min(xs) - margin_m - g.origin_x) / res) * res + g.origin_x)
        y0 = min(g.origin_y, math.floor((min(ys) - margin_m - g.origin_y) / res) * res + g.origin_y)
        x1 = max(g.origin_x + g.width * res, max(xs) + margin_m)
        y1 = max(g.origin_y + g.height * res, max(ys) + margin_m)
        dc, dr = int(round((g.origin_x - x0) / res)), int(round((g.origin_y - y0) / res))
        width = max(dc + g.width, int(math.ceil((x1 - x0) / res)))
        height = max(dr + g.height, int(math.ceil((y1 - y0) / res)))
        if (dc, dr, width, height) == (0, 0, g.width, g.height):
            return cls(costs, g, cost_weight, unknown_cost)
        extended = np.full((height, width), UNKNOWN, np.int8)
        extended[dr:dr + g.height, dc:dc + g.width] = costs
        return cls(extended, GridGeometry(res, width, height, x0, y0), cost_weight, unknown_cost)


class Planner(Plugin):
    """Global planner: A* over the hazard cost map with line-of-sight smoothing; replans ≥ 1 Hz and when blocked."""

    class Params(BaseModel):
        map_frame: str = "map"
        base_frame: str = "base_link"
        replan_hz: float = Field(1.0, gt=0, description="plans per second of the run's clock while a goal is active")
        cost_weight: float = Field(4.0, ge=0, description="a cell at cost 98 (next to the inscribed zone) costs "
                                   "1 + cost_weight times free ground per metre: how far round a hazard is "
                                   "worth driving to keep clear of it")
        unknown_cost: float = Field(1.5, ge=1, description="cost per metre of unknown ground, relative to free: "
                                    "above 1, known ground is preferred where the detour is short")
        smoothing_tolerance: float = Field(0.05, ge=0, description="a shortcut may raise the path's cost by "
                                           "this fraction of the stretch it replaces")
        waypoint_spacing_m: float = Field(0.25, gt=0, description="the published plan's spacing")
        stray_m: float = Field(0.6, gt=0, description="replan when the rover is further than this from the plan")
        goal_tolerance_m: float = Field(0.2, ge=0, description="a goal too close to a hazard for the footprint is "
                                        "planned to the nearest cell the footprint can reach within this (keep it "
                                        "under the navigator's goal tolerance, which then counts it reached)")
        start_escape_m: float = Field(0.5, ge=0, description="inscribed cells within this of the rover are made "
                                      "passable (at the highest cost): a rover inside the inflation must get out")

    inputs = {"costmap": Input(OccupancyGrid, queue=1), "plan_request": Input(PlanRequest, queue=10)}
    outputs = {"plan": Output(Path), "plan_result": Output(PlanResult)}

    def on_start(self) -> None:
        # Compile (or load from numba's on-disk cache) the search before the first goal: a cold
        # compile takes seconds, which the navigator would take for a dead planner.
        t = time.perf_counter()
        warm = np.ones((8, 8), np.float32)
        cells = astar(warm, (0, 0), (7, 7)).cells
        smoothing.densify(smoothing.smooth(cells, warm), 1.0)
        smoothing.path_cost(cells.astype(float), warm)
        self.log.debug("search ready in %.2f s", time.perf_counter() - t)
        p = self.params
        self.pose = EstimatedPose(self.tf, p.map_frame, p.base_frame, timeout_s=0.0)
        self.costmap: tuple[np.ndarray, GridGeometry] | None = None
        self.request: PlanRequest | None = None
        self.plan_xy: np.ndarray | None = None     # the current plan's points (map)
        # A recovery's clearing lasts until the rover has left the cleared disc: the plans made
        # meanwhile (periodic ones too) must not trap it again in what it was let out of.
        self.clear: tuple[float, tuple[float, float] | None] | None = None
        self.plans = 0
        self.every(1.0 / p.replan_hz, lambda: self.replan("period"))
        self.log.info("planner: A* + smoothing, replanning at %.1f Hz, cost weight %.1f, unknown %.1f×",
                      p.replan_hz, p.cost_weight, p.unknown_cost)

    def on_plan_request(self, msg: PlanRequest) -> None:
        if not msg.active:
            if self.request is not None and msg.goal_id in ("", self.request.goal_id):
                self.log.info("stopped planning for %s", self.request.goal_id)
                self.request, self.plan_xy = None, None
            return
        new = self.request is None or msg.goal_id != self.request.goal_id
        self.request = msg
        if new:
            self.plan_xy, self.clear = None, None
        if msg.clear_radius > 0:
            self.clear = (msg.clear_radius, None)      # centred where the rover is at the next plan
        self.replan("request" if new or not msg.replan else "replan")

    def on_costmap(self, msg: OccupancyGrid) -> None:
        if msg.header.frame_id and msg.header.frame_id != self.params.map_frame:
            self.log.warning("ignored a cost map in %r: plans are made in %r", msg.header.frame_id, self.params.map_frame)
            return
        try:
            self.costmap = from_occupancy(msg)
        except ValueError as e:
            self.log.warning("ignored a cost map: %s", e)
            return
        if self.request is not None and self.plan_xy is not None and self._blocked():
            self.replan("blocked")

    def _blocked(self) -> bool:
        """Whether the current plan, ahead of the rover, crosses an inscribed or lethal cell of the map."""
        costs, g = self.costmap
        row, col = g.to_cell(self.plan_xy[:, 0], self.plan_xy[:, 1])
        inside = g.contains(row, col)
        try:
            base = self.pose.at(0, wait=False)
        except TransformError:
            return False
        # Cells under and right round the rover are where it is: they cannot block it.
        ahead = np.hypot(self.plan_xy[:, 0] - base.translation[0], self.plan_xy[:, 1] - base.translation[1]) > 0.5
        return bool(np.any(costs[row[inside & ahead], col[inside & ahead]] >= INSCRIBED))

    def replan(self, trigger: str) -> None:
        req = self.request
        if req is None:
            return
        p = self.params
        stamp = self.now()
        header = Header(stamp=stamp, frame_id=p.map_frame)
        if self.costmap is None:
            return self._result(header, req, False, "no cost map yet", trigger)
        try:
            base = self.pose.at(0, wait=False)
        except TransformError as e:
            return self._result(header, req, False, f"no pose in {p.map_frame} yet: {e}", trigger)
        start = tuple(float(v) for v in base.translation[:2])
        if trigger == "period" and self.plan_xy is not None and self._strayed(start):
            trigger = "strayed"
        g = req.goal.pose.position
        goal_yaw = req.goal.pose.orientation.yaw()
        t = time.perf_counter()
        clear_radius = 0.0
        if self.clear is not None:
            radius, centre = self.clear
            centre = centre or start
            self.clear = (radius, centre) if math.dist(centre, start) <= radius + 0.5 else None
            clear_radius = radius if self.clear is not None else 0.0
        path, reason, cost = plan_path(*self.costmap, start, (g.x, g.y), p, clear_radius=clear_radius)
        ms = (time.perf_counter() - t) * 1e3
        if path is None:
            self.plan_xy = None
            return self._result(header, req, False, reason, trigger, planning_ms=ms)
        self.plan_xy = path
        plan = Path.from_points(header, path, end_yaw=goal_yaw)
        self.publish("plan", plan)
        length = float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0
        offset = float(math.hypot(path[-1][0] - g.x, path[-1][1] - g.y))
        self._result(header, req, True, "", trigger, path=plan, length_m=length, cost=cost, planning_ms=ms,
                     goal_offset_m=offset)

    def _strayed(self, xy) -> bool:
        d = np.hypot(self.plan_xy[:, 0] - xy[0], self.plan_xy[:, 1] - xy[1])
        return bool(d.min() > self.params.stray_m)

    def _result(self, header: Header, req: PlanRequest, ok: bool, reason: str, trigger: str, **kw) -> None:
        self.plans += 1
        if not ok:
            self.log.info("no plan for %s (%s): %s", req.goal_id, trigger, reason)
        elif trigger not in ("period",):
            self.log.info("plan for %s (%s): %.1f m, %.0f ms", req.goal_id, trigger, kw["length_m"], kw["planning_ms"])
        self.publish("plan_result", PlanResult(header=header, goal_id=req.goal_id, ok=ok, reason=reason,
                                               trigger=trigger, **kw))


def _nearest_free(cost: np.ndarray, cell: tuple[int, int], radius_cells: float) -> tuple[int, int] | None:
    """The passable cell nearest ``cell`` within ``radius_cells``, or None."""
    r = int(math.ceil(radius_cells))
    r0, c0 = max(cell[0] - r, 0), max(cell[1] - r, 0)
    patch = cost[r0:cell[0] + r + 1, c0:cell[1] + r + 1]
    rows, cols = np.nonzero(np.isfinite(patch))
    if not len(rows):
        return None
    d = np.hypot(rows + r0 - cell[0], cols + c0 - cell[1])
    k = int(np.argmin(d))
    return (int(rows[k] + r0), int(cols[k] + c0)) if d[k] <= radius_cells else None


def plan_path(costs: np.ndarray, geometry: GridGeometry, start, goal, p: "Planner.Params",
              clear_radius: float = 0.0) -> tuple[np.ndarray | None, str, float]:
    """The smoothed path (M × 2, map metres) from ``start`` to ``goal`` over a cost map, with its cost
    in metres of free ground; or None and why not."""
    grid = PlanGrid.covering(costs, geometry, [start, goal], 2.0, p.cost_weight, p.unknown_cost)
    g = grid.geometry
    cost = grid.cost.copy()
    (sr, sc), (gr, gc) = (tuple(int(v) for v in g.to_cell(*start)), tuple(int(v) for v in g.to_cell(*goal)))
    goal_cost = int(grid.raw[gr, gc])
    if goal_cost == 100:
        return None, f"the goal ({goal[0]:.2f}, {goal[1]:.2f}) is in a hazard (a rock, step or slope the rover " \
                     "cannot take)", 0.0
    if goal_cost == INSCRIBED:
        # Nav2's planner tolerance: a goal the footprint cannot reach exactly is planned to the
        # nearest cell it can, if that lies within goal_tolerance_m (the navigator counts it reached).
        near = _nearest_free(grid.cost, (gr, gc), p.goal_tolerance_m / g.resolution)
        if near is None:
            return None, (f"the goal ({goal[0]:.2f}, {goal[1]:.2f}) is too close to a hazard for the rover's "
                          f"footprint (no free cell within {p.goal_tolerance_m:.2f} m)"), 0.0
        (gr, gc), goal = near, tuple(float(v) for v in g.to_point(*near))
    # The rover may stand in the inflation (or, in a recovery, on what the map wrongly holds for a
    # hazard): let it out at the highest traversable cost rather than refuse to plan.
    escape = max(p.start_escape_m, clear_radius)
    r = int(math.ceil(escape / g.resolution))
    r0, r1, c0, c1 = max(sr - r, 0), min(sr + r + 1, g.height), max(sc - r, 0), min(sc + r + 1, g.width)
    rows, cols = np.mgrid[r0:r1, c0:c1]
    near = np.hypot(rows - sr, cols - sc) * g.resolution <= escape
    patch = cost[r0:r1, c0:c1]
    raw = grid.raw[r0:r1, c0:c1]
    relax = near & ((raw == INSCRIBED) | ((raw == 100) & (clear_radius > 0) &
                                        (np.hypot(rows - sr, cols - sc) * g.resolution <= clear_radius)))
    patch[relax] = 1.0 + p.cost_weight
    result = astar(cost, (sr, sc), (gr, gc))
    if not result.found:
        return None, result.reason or "no path", 0.0
    points = smoothing.smooth(result.cells, cost, p.smoothing_tolerance)
    path_cost = smoothing.path_cost(points, cost)
    points = smoothing.densify(points, p.waypoint_spacing_m / g.resolution)
    x, y = g.to_point(points[:, 0], points[:, 1])
    path = np.column_stack([x, y])
    path[0], path[-1] = start, goal                   # exactly from the rover to the goal
    return path, "", float(path_cost * g.resolution)
