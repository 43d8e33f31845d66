"""Loop-closure settings and the check that keeps wrong closures out of the pose graph.

A closure's *correction* is the rigid motion, in the map frame, that would take the scan's
current estimate to where the match puts it. A closure that needs almost none agrees with the
map as it is and goes in at once. One that needs a real correction must be confirmed: local SLAM
is accurate over a short stretch, so genuine closures of nearby scans ask for the same correction,
while matches fooled by a repeating or half-seen place ask for different ones. It goes in when
``min_agreeing`` candidates from recent scans agree on it (the idea of group verification, as in
Olson's single-cluster graph partitioning, 2009, kept to its simplest form). Behind this stay the
robust loss and the removal of closures still far off after solving.

Where the odometry under the SLAM is better than such closures (a gyro's heading with a visual
odometry's distance), ``drift_per_m`` bounds a correction by the drift that odometry could have
gathered since the submap was made: a larger one is the match's error, not the odometry's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from sojourn.core.params import Settings
from sojourn.plugins.slam.pose_graph import between, compose


class LoopClosureConfig(Settings):
    enabled: bool = Field(True, description="search for loop closures at all. Off where the odometry under the "
                          "SLAM holds better than closures among few features would (launch/navigate.yaml: the "
                          "gyro's heading with the visual odometry's distance, 0.1 m at the goals without "
                          "closures against 0.4 m with them in nav_moderate, docs/navigation.md)")
    background: bool = Field(True, description="search on a thread of its own, so a live scan's pose goes out "
                             "before its search ends and the next scan is matched while it runs. Runs over files "
                             "(slam.for_files) keep the search in line unless this is set: nothing waits there, "
                             "and the thread's switching costs more than it overlaps on two cores")
    latency: int = Field(1, ge=0, description="a search's closures enter the graph this many added scans after "
                         "its scan (waiting for it if it is still running): the time the search has while the scans "
                         "go on, a bound on how late a closure comes, and the same scan on any machine, with the "
                         "thread or without")
    threshold: float = Field(0.55, ge=0, le=1, description="minimum match score (mean occupancy probability under "
                             "the scan's points, see matching.py; 0.1 none agree … 0.97 all on sure walls) of a "
                             "closure (the thesis's LoopClosureThreshold, in this score's unit)")
    search_radius: float = Field(3.0, gt=0, description="finished submaps that hold a scan within this distance "
                                 "of the new scan's estimated pose are searched (the thesis's "
                                 "LoopClosureSearchRadius), m")
    linear_window: float = Field(1.5, gt=0, description="± m around the estimate the search covers: the drift "
                                 "a closure can correct")
    angular_window: float = Field(math.radians(20), gt=0, description="± rad the search covers")
    every: int = Field(2, ge=1, description="search on every n-th added scan (Cartographer's sampling ratio)")
    min_node_gap: int = Field(0, ge=0, description="only submaps whose newest scan is this many scans older; "
                              "0 means one submap's worth (scans_per_submap), so closures are revisits")
    max_submaps: int = Field(2, ge=1, description="a search tries at most this many finished submaps, the "
                             "nearest first")
    cooldown: int = Field(20, ge=0, description="a submap that just closed a loop is not searched again for "
                          "this many added scans: the closure pins it already, and searches cost")
    depth: int = Field(6, ge=1, le=10, description="branch-and-bound levels: the coarsest block is 2^(depth-1) cells")
    min_points: int = Field(30, ge=3, description="scans with fewer points are not used to close loops")
    max_spread: float = Field(0.15, gt=0, description="a match whose score stays near its peak over a wider "
                              "spread than this (m, see matching.response_spread) is ambiguous, e.g. a corridor "
                              "the scan slides along, and is dropped")
    spread_radius: float = Field(0.5, gt=0, description="± m around a match over which the spread is measured")
    agreement_distance: float = Field(0.15, gt=0, description="two corrections agree within this distance, m; a "
                                      "correction this small goes in unconfirmed")
    agreement_angle: float = Field(math.radians(2.0), gt=0, description="… and within this angle, rad")
    min_agreeing: int = Field(2, ge=1, description="candidates that must agree on a real correction (1: no check)")
    pending_scans: int = Field(20, ge=1, description="a candidate waits this many added scans for confirmation")
    max_error: float = Field(5.0, gt=0, description="a closure still this many σ off after solving is removed")
    extra_sigma_xy: float = Field(0.0, ge=0, description="added in quadrature to a closure's σ in x and y, m: "
                                  "a 2D LiDAR among low rocks cuts them at other heights from another viewpoint, "
                                  "so a closure can be off by more than its match's spread says; with a good "
                                  "odometry under the SLAM this lets the odometry outweigh such closures")
    extra_sigma_theta: float = Field(0.0, ge=0, description="… and in θ, rad")
    drift_per_m: float | None = Field(None, gt=0, description="the prior's drift, m per m driven: a closure "
                                      "whose correction moves the scan further than drift_floor + this × the "
                                      "distance driven since the submap's first scan is refused, as the "
                                      "odometry under the SLAM could not have drifted so far. For an odometry "
                                      "better than closures among few features are (launch/navigate.yaml: the "
                                      "gyro's heading with the visual odometry's distance, ~0.2 % of the distance "
                                      "at nav_moderate's goals). None: no such check")
    drift_floor: float = Field(0.1, ge=0, description="… m allowed however short the distance (the scan match's own error)")
    drift_angle_per_m: float = Field(math.radians(0.05), ge=0, description="… and the heading's drift, rad per "
                                     "m, with drift_angle_floor; checked only with drift_per_m set")
    drift_angle_floor: float = Field(math.radians(1.0), ge=0, description="… rad allowed however short the distance")


@dataclass
class Candidate:
    submap: int                 # the submap's index
    submap_node: int            # the submap's first node
    node: int
    relative: np.ndarray        # node's pose in submap_node's frame
    covariance: np.ndarray
    score: float
    correction: np.ndarray      # (x, y, θ) in map: closure pose = correction ∘ estimate


def correction(origin_estimate: np.ndarray, node_estimate: np.ndarray, relative: np.ndarray) -> np.ndarray:
    closed = compose(origin_estimate, relative)
    return compose(closed, between(node_estimate, np.zeros(3)))


class Verifier:
    """Holds candidates until they are confirmed; ``offer`` returns the ones to add now."""

    def __init__(self, config: LoopClosureConfig):
        self.config = config
        self.pending: list[Candidate] = []

    def small(self, c: np.ndarray) -> bool:
        return self.agree(c, np.zeros(3))

    def agree(self, a: np.ndarray, b: np.ndarray) -> bool:
        d = between(a, b)
        return math.hypot(d[0], d[1]) <= self.config.agreement_distance and abs(d[2]) <= self.config.agreement_angle

    def within_drift(self, candidate: Candidate, driven_m: float) -> bool:
        """Whether the correction is one the prior's drift over ``driven_m`` could explain."""
        cfg, c = self.config, candidate.correction
        if cfg.drift_per_m is None:
            return True
        return (math.hypot(c[0], c[1]) <= cfg.drift_floor + cfg.drift_per_m * driven_m
                and abs(c[2]) <= cfg.drift_angle_floor + cfg.drift_angle_per_m * driven_m)

    def offer(self, candidate: Candidate) -> list[Candidate]:
        cfg = self.config
        self.pending = [p for p in self.pending if candidate.node - p.node <= cfg.pending_scans]
        if cfg.min_agreeing <= 1 or self.small(candidate.correction):
            return [candidate]
        group = [p for p in self.pending if self.agree(p.correction, candidate.correction)]
        if len(group) + 1 >= cfg.min_agreeing:
            self.pending = [p for p in self.pending if p not in group]
            return [*group, candidate]
        self.pending.append(candidate)
        return []
