"""2D SLAM after Hess et al., "Real-Time Loop Closure in 2D LIDAR SLAM" (ICRA 2016).

``Slam2D.add_scan`` is the whole algorithm, top to bottom:

    motion filter → local SLAM (the odometry's step, scaled by the distance scale learnt so far, as
    the prior; correlative search, Gauss–Newton refinement against the older active submap, and
    with ``refine_with: lines`` a last point-to-line step against its returns, lines.py) → the
    odometry's scale updated from the match (odometry_scale.py) → pose-graph node (the matcher's
    factor; the odometry's for a scan that could not be matched, or beside the match's with
    ``pose_graph.odometry_beside_matches``) → submap insertion → loop
    closure (started on the search thread: branch and bound against the nearest finished
    submaps, checks against ambiguity, refinement; folded in ``latency`` scans later: checks
    against disagreement, robust factor, re-solve, removal of closures that still disagree)

Frames: ``local`` is local SLAM's frame, in which the submaps are built; ``map`` is the
optimised one (global SLAM). Both start at the first scan's odometry pose, so map, odom and the
rover's start coincide, as in the thesis. Poses are (x, y, θ) numpy arrays.
"""

from __future__ import annotations

import math
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field

from sojourn.core.params import Settings

from sojourn.plugins.slam.grid import GridConfig, ProbabilityGrid
from sojourn.plugins.slam.loop_closure import Candidate, LoopClosureConfig, Verifier, correction
from sojourn.plugins.slam.lines import refine_to_lines
from sojourn.plugins.slam.matching import (LocalMatchConfig, correlative_search, point_covariance, refine,
                                           response_spread, transform)
from sojourn.plugins.slam.odometry_scale import OdometryScale, OdometryScaleConfig
from sojourn.plugins.slam.pose_graph import PoseGraph, PoseGraphConfig, between, compose
from sojourn.plugins.slam.scan import Scan, ScanConfig, spread_subsample, voxel_filter
from sojourn.plugins.slam.submaps import SubmapConfig, Submaps, assemble


#: m between two scans' odometry beyond which the odometry is taken to have jumped (reset).
_MAX_ODOMETRY_STEP = 5.0


class MotionFilterConfig(Settings):
    """A scan is added when the rover has moved enough since the last one (as slam_toolbox's
    minimum_travel_distance/heading and Cartographer's motion filter)."""
    distance: float = Field(0.2, ge=0, description="m travelled")
    angle: float = Field(math.radians(10), ge=0, description="rad turned")
    time: float = Field(10.0, gt=0, description="s elapsed, even standing still")


class SlamConfig(Settings):
    scan: ScanConfig = Field(default_factory=ScanConfig)
    motion_filter: MotionFilterConfig = Field(default_factory=MotionFilterConfig)
    submaps: SubmapConfig = Field(default_factory=SubmapConfig)
    local: LocalMatchConfig = Field(default_factory=LocalMatchConfig)
    odometry_scale: OdometryScaleConfig = Field(default_factory=OdometryScaleConfig)
    min_local_score: float = Field(0.25, ge=0, le=1, description="a local match scoring below this is not "
                                   "trusted: the odometry carries the pose")
    min_local_points: int = Field(10, ge=3, description="scans with fewer points are placed by odometry alone")
    loop_closure: LoopClosureConfig = Field(default_factory=LoopClosureConfig)
    pose_graph: PoseGraphConfig = Field(default_factory=PoseGraphConfig)
    map: GridConfig = Field(default_factory=GridConfig, description="the published map's resolution and hit/miss model")


@dataclass
class Node:
    stamp: int
    local: np.ndarray           # pose in the local SLAM frame
    odom: np.ndarray | None     # odometry pose at the scan (None in an odometry gap)
    scan: Scan                  # hits/misses in base frame, at map resolution
    loop_points: np.ndarray     # sparse points for loop closure search


@dataclass
class AddResult:
    added: bool
    pose: np.ndarray            # in map
    score: float = math.nan     # the local match's score (nan: placed by odometry)
    loop_closures: int = 0


@dataclass
class Stats:
    scans_in: int = 0
    scans_added: int = 0
    matched: int = 0
    loop_searches: int = 0
    loop_closures: int = 0
    loops_ambiguous: int = 0
    loops_rejected: int = 0
    loops_beyond_drift: int = 0
    odometry_gaps: int = 0
    line_refinements: int = 0       # matches whose last step the lines made (refine_with: lines)
    odometry_scale: float = 1.0
    extra: dict = field(default_factory=dict)


class Slam2D:
    def __init__(self, config: SlamConfig | None = None):
        self.config = c = config or SlamConfig()
        self.submaps = Submaps(c.submaps)
        self.graph = PoseGraph(c.pose_graph)
        self.nodes: list[Node] = []
        self.stats = Stats()
        self.verifier = Verifier(c.loop_closure)
        self.odometry_scale = OdometryScale(c.odometry_scale)
        self._closed_at: dict[int, int] = {}          # submap index → node of its last closure
        self._driven: list[float] = []                # per node: the distance driven to it (local SLAM), m
        self._searches: deque[tuple[int, Future]] = deque()   # loop-closure searches not folded in yet
        self._pool: ThreadPoolExecutor | None = None

    # -- the algorithm -------------------------------------------------------------------------
    def add_scan(self, stamp: int, scan: Scan, odom: np.ndarray | None) -> AddResult:
        """Take one scan (base frame) with the odometry pose at its stamp (None if there is none)."""
        c = self.config
        self.stats.scans_in += 1
        delta = self._odometry_delta(odom)              # motion since the last node; None in a gap
        if self.nodes and delta is not None and not self._moved(stamp, delta):
            return AddResult(False, self.pose_at(odom))

        hits = voxel_filter(scan.hits, c.scan.voxel_size)
        if not self.nodes:
            prior = odom if odom is not None else np.zeros(3)
        else:
            prior = (compose(self.nodes[-1].local, self.odometry_scale.scaled(delta)) if delta is not None
                     else self.nodes[-1].local)
        local, cov, score, by_lines = self._match_locally(hits, prior, gap=bool(self.nodes) and delta is None)
        if cov is not None and delta is not None and self.nodes and (
                by_lines or c.odometry_scale.evidence == "all_matches"):
            last = self.nodes[-1].local
            self.odometry_scale.observe(delta, between(last, local), _in_frame(cov, last[2])[:2, :2])
            self.stats.odometry_scale = self.odometry_scale.value

        node = self._add_node(stamp, scan, hits, local, cov, odom, delta)
        self.submaps.insert(node, local, scan.hits, scan.misses, scan.origin)
        closures = self._close_loops(node)
        self.stats.scans_added += 1
        return AddResult(True, self.graph.pose(node), score, closures)

    def _odometry_delta(self, odom: np.ndarray | None) -> np.ndarray | None:
        if not self.nodes:
            return np.zeros(3)
        last = self.nodes[-1].odom
        if odom is None or last is None:
            return None
        delta = between(last, odom)
        # An odometry that jumps (a restart, a reset) says nothing about the motion: treat as a gap.
        return None if math.hypot(delta[0], delta[1]) > _MAX_ODOMETRY_STEP else delta

    def _moved(self, stamp: int, delta: np.ndarray) -> bool:
        m = self.config.motion_filter
        return (math.hypot(delta[0], delta[1]) >= m.distance or abs(delta[2]) >= m.angle
                or (stamp - self.nodes[-1].stamp) * 1e-9 >= m.time)

    def _match_locally(self, hits: np.ndarray, prior: np.ndarray, gap: bool
                       ) -> tuple[np.ndarray, np.ndarray | None, float, bool]:
        """The scan's pose in the local frame, the covariance of the match (None: not matched), its
        score, and whether the lines made its last step."""
        c = self.config
        submap = self.submaps.matching_submap()
        if submap is None or len(hits) < c.min_local_points:
            return prior, None, math.nan, False
        field = submap.field(c.local.blur_sigma)
        start, _ = (correlative_search(field, spread_subsample(hits, c.local.search_points), prior, c.local,
                                       scale=3.0 if gap else 1.0)
                    if c.local.linear_window > 0 else (prior, 0.0))
        # By default the refinement is pulled towards the search's result, not the odometry: the
        # search has weighed the odometry already (as Cartographer does after its online
        # correlative search). An odometry better than the matches (a gyro's heading) is the pull.
        # In an odometry gap the prior is only the last pose: no pull towards it then.
        pull = prior if c.local.refine_towards == "odometry" and not gap else start
        pose, cov, by_lines = self._refine(submap, hits, start, pull)
        score = field.score(transform(pose, hits))
        if score < c.min_local_score:
            return prior, None, score, False
        self.stats.matched += 1
        self.stats.line_refinements += by_lines
        return pose, cov, score, by_lines

    def _refine(self, submap, hits: np.ndarray, start: np.ndarray, pull: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, bool]:
        """The match's last step, from ``start``, pulled towards ``pull``: the pose, its covariance,
        and whether the lines made it."""
        c = self.config.local
        pose, cov = refine(submap.field(c.blur_sigma), hits, start, pull, c)
        if c.refine_with == "lines":
            # From the grid's optimum (a basin the lines' nearest-point associations lack), the
            # returns' own lines decide the last centimetres.
            found = refine_to_lines(submap.line_map(c.lines), hits, pose, pull, c.translation_weight,
                                    c.rotation_weight)
            if found is not None:
                # Where the two disagree (a corner half seen, a wrong association), the line
                # match is no surer than their difference: its σ is floored by it, so the pose
                # graph can still undo it.
                moved = found[0] - pose
                floor_xy = max(c.lines.min_sigma_xy, math.hypot(moved[0], moved[1]))
                floor_theta = max(c.lines.min_sigma_theta, abs(math.remainder(moved[2], math.tau)))
                pose, jac, residual = found
                return pose, point_covariance(jac, residual, floor_xy, floor_theta), True
        return pose, cov, False

    def _add_node(self, stamp: int, scan: Scan, hits: np.ndarray, local: np.ndarray, cov: np.ndarray | None,
                  odom: np.ndarray | None, delta: np.ndarray | None) -> int:
        c = self.config
        sparse = spread_subsample(voxel_filter(scan.hits, c.scan.loop_voxel_size), c.scan.loop_max_points)
        if not self.nodes:
            i = self.graph.add_node(local)
        else:
            prev = len(self.nodes) - 1
            step = between(self.nodes[prev].local, local)
            i = self.graph.add_node(compose(self.graph.pose(prev), step))
            # The match has weighed the odometry through its prior, weakly (the search's penalty),
            # so by default the odometry's factor stands in only for scans that could not be
            # matched; an odometry better than the matches over a step goes in beside them.
            if cov is not None:
                self.graph.add_between(prev, i, step, _in_frame(cov, local[2]))
            if delta is not None and (cov is None or c.pose_graph.odometry_beside_matches):
                delta = self.odometry_scale.scaled(delta)
                self.graph.add_between(prev, i, delta, self.graph.odometry_covariance(delta))
            elif cov is None:                          # neither matched nor measured: keep the chain
                self.graph.add_between(prev, i, step, np.diag([1.0, 1.0, 0.5]) ** 2)
                self.stats.odometry_gaps += 1
        self.graph.update()
        self.nodes.append(Node(stamp, local, odom, scan, sparse))
        self._driven.append(self._driven[-1] + math.hypot(*between(self.nodes[-2].local, local)[:2])
                            if len(self.nodes) > 1 else 0.0)
        return i

    def _close_loops(self, node: int) -> int:
        """Start the loop-closure search for the new node — on the search thread, unless
        ``loop_closure.background`` is off — and fold in the searches that are due: those of the
        node ``latency`` scans back (waiting for them if they are still running). So the scan
        stream goes on while a search runs, and the result does not depend on how fast the thread
        was, nor on whether there was one: the same closures enter at the same scan."""
        lc = self.config.loop_closure
        job = self._loop_search(node)
        if job is not None:
            if lc.background:
                if self._pool is None:
                    self._pool = ThreadPoolExecutor(1, thread_name_prefix="loop-closure")
                self._searches.append((node, self._pool.submit(self._search, *job)))
            else:
                done: Future = Future()
                done.set_result(self._search(*job))
                self._searches.append((node, done))
        return self._fold_in(node - lc.latency)

    def finish(self) -> int:
        """Wait for the loop-closure searches still running and fold them in (at the end of a run,
        before the trajectory and map are read); the closures added."""
        return self._fold_in(math.inf)

    def _loop_search(self, node: int) -> tuple[int, list[int], np.ndarray] | None:
        """What to search for ``node``: the nearest finished submaps (by the estimate now)."""
        lc = self.config.loop_closure
        nd = self.nodes[node]
        if not lc.enabled or node % lc.every or len(nd.loop_points) < lc.min_points:
            return None
        gap = lc.min_node_gap or self.config.submaps.scans_per_submap
        poses = self.graph.poses()
        near = []
        for submap in self.submaps.all:
            if not submap.finished or node - submap.nodes[-1] < gap:
                continue
            if node - self._closed_at.get(submap.index, -lc.cooldown - 1) <= lc.cooldown:
                continue
            distance = np.hypot(*(poses[submap.nodes, :2] - poses[node, :2]).T).min()
            if distance <= lc.search_radius:
                near.append((distance, submap.index))
        return (node, [index for _, index in sorted(near)[:lc.max_submaps]], poses) if near else None

    def _search(self, node: int, submaps: list[int], poses: np.ndarray) -> list[Candidate | str]:
        """The matches of one node against its submaps (on the search thread: it reads only what
        no longer changes — finished submaps, the node's scan, a copy of the poses)."""
        return [self._match_submap(node, self.submaps.all[index], poses) for index in submaps]

    def _fold_in(self, due: float) -> int:
        """The searches of nodes up to ``due``: checked, added to the graph, solved."""
        accepted = []
        while self._searches and self._searches[0][0] <= due:
            node, future = self._searches.popleft()
            for outcome in future.result():
                self.stats.loop_searches += 1
                if outcome == "ambiguous":
                    self.stats.loops_ambiguous += 1
                if not isinstance(outcome, Candidate):
                    continue
                if not self.verifier.within_drift(outcome, self._driven[node] - self._driven[outcome.submap_node]):
                    self.stats.loops_beyond_drift += 1
                    continue
                accepted += self.verifier.offer(outcome)
                self._closed_at.update({c.submap: node for c in accepted})
        for c in accepted:
            self.graph.add_loop(c.submap_node, c.node, c.relative, c.covariance)
            self.stats.extra.setdefault("loop_scores", []).append(round(c.score, 3))
        if accepted:
            self._solve_loops()
        self.stats.loop_closures += len(accepted)
        return len(accepted)

    def _match_submap(self, node: int, submap, poses: np.ndarray) -> Candidate | str:
        """Branch and bound over the window around the scan's estimate in the submap, then
        refinement: a candidate closure, or why not ("none": nothing scores above the threshold;
        "ambiguous": the score stays near its peak over too wide a spread)."""
        c, lc = self.config, self.config.loop_closure
        here, origin = poses[node], poses[submap.origin_node]
        # The submap's grid is in the local frame: the scan's estimated pose in that frame.
        guess = compose(submap.origin_local, between(origin, here))
        bnb = submap.branch_and_bound(c.local.blur_sigma, lc.depth,
                                      int(math.ceil(lc.linear_window / c.submaps.grid.resolution)))
        found = bnb.search(self.nodes[node].loop_points, guess, lc.linear_window, lc.angular_window, lc.threshold)
        if found is None:
            return "none"
        coarse, score = found
        if response_spread(submap.field(c.local.blur_sigma), self.nodes[node].loop_points, coarse,
                           lc.spread_radius) > lc.max_spread:
            return "ambiguous"
        hits = voxel_filter(self.nodes[node].scan.hits, c.scan.voxel_size)
        pose, cov, _ = self._refine(submap, hits, coarse, coarse)
        relative = between(submap.origin_local, pose)           # node in the submap's first node
        cov = cov + np.diag([lc.extra_sigma_xy ** 2, lc.extra_sigma_xy ** 2, lc.extra_sigma_theta ** 2])
        return Candidate(submap.index, submap.origin_node, node, relative, _in_frame(cov, pose[2]), score,
                         correction(origin, here, relative))

    def _solve_loops(self) -> None:
        self.graph.update(extra_iterations=3)
        lc = self.config.loop_closure
        # The newest loop first, each removal re-solving the graph the older ones are checked on.
        errors, k = self.graph.loop_errors(), len(self.graph.loops)
        while k > 0:
            far = np.flatnonzero(errors[:k] > lc.max_error)
            if len(far) == 0:
                break
            k = int(far[-1])
            self.graph.remove_loop(k)
            self.stats.loops_rejected += 1
            errors = self.graph.loop_errors(k)

    # -- outputs -------------------------------------------------------------------------------
    def pose_at(self, odom: np.ndarray | None) -> np.ndarray:
        """The rover's pose in map now: the last node's optimised pose moved on by the odometry."""
        if not self.nodes:
            return odom if odom is not None else np.zeros(3)
        last = self.nodes[-1]
        if odom is None or last.odom is None:
            return self.graph.pose(len(self.nodes) - 1)
        return compose(self.graph.pose(len(self.nodes) - 1), self.odometry_scale.scaled(between(last.odom, odom)))

    def map_to_odom(self, odom: np.ndarray) -> np.ndarray:
        """REP-105's map → odom: the correction the SLAM applies to the odometry."""
        return compose(self.pose_at(odom), between(odom, np.zeros(3)))

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """Stamps (ns) and optimised poses of the scans added."""
        return np.array([n.stamp for n in self.nodes], dtype=np.int64), self.graph.poses(exact=True)

    def build_map(self) -> ProbabilityGrid:
        """The map in ``map``: the submaps, each moved by its first node's optimised pose."""
        poses = self.graph.poses(exact=True)
        corrections = [compose(poses[s.origin_node], between(s.origin_local, np.zeros(3)))
                       for s in self.submaps.all]
        return assemble(self.submaps.all, corrections, self.config.map).cropped()


def for_files(config: SlamConfig) -> SlamConfig:
    """``config`` for a run over a file (a recording, a log): the loop-closure searches in line
    with the scans unless the settings say otherwise. The thread keeps a live scan stream from
    waiting on a search; over a file nothing waits, and on two cores the thread's switching cost
    20 % (bench/slam.py). The result is the same either way (``latency``)."""
    lc = config.loop_closure
    if "background" in lc.model_fields_set:
        return config
    return config.model_copy(update={"loop_closure": lc.model_copy(update={"background": False})})


def _in_frame(cov: np.ndarray, theta: float) -> np.ndarray:
    """A covariance of (x, y, θ) in the parent frame's axes, expressed in the child's axes (the
    tangent space of gtsam's between-factors)."""
    c, s = math.cos(theta), math.sin(theta)
    r = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    return r @ cov @ r.T
