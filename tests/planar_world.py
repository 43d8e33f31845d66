"""A small planar world for SLAM tests: walls and round pillars, a 2D range finder cast into them,
a loop to drive, and an odometer that drifts. Everything seeded, everything exact where it can be.

Also a plugin (``PlanarRover``) that drives the loop in real time and publishes what a rover
would: the scan, odom → base_link on TF and the scanner's static mount.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, Field

from sojourn.core.plugin import Output, Plugin
from sojourn.core.tf import to_msg
from sojourn.core.transforms import RigidTransform
from sojourn.schemas import Header, LaserScan, Odometry, Pose, Quaternion, Vector3
from sojourn.schemas.nav import PoseWithCovariance


class World:
    """A ring corridor: an outer box, an inner box, and pillars in the corridor."""

    def __init__(self, seed: int = 0, outer=(-2.0, -2.0, 18.0, 10.0), inner=(2.0, 2.0, 14.0, 6.0), pillars: int = 14):
        rng = np.random.default_rng(seed)
        segs = []
        for x0, y0, x1, y1 in (outer, inner):
            corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
            segs += [(*corners[i], *corners[(i + 1) % 4]) for i in range(4)]
        self.segments = np.array(segs, dtype=float)
        circles = []
        while len(circles) < pillars:
            c = rng.uniform([outer[0] + 0.5, outer[1] + 0.5], [outer[2] - 0.5, outer[3] - 0.5])
            in_inner = inner[0] - 0.5 < c[0] < inner[2] + 0.5 and inner[1] - 0.5 < c[1] < inner[3] + 0.5
            on_path = np.min(np.hypot(*(loop_path(200)[:, :2] - c).T)) < 0.9
            if not in_inner and not on_path:
                circles.append((*c, rng.uniform(0.15, 0.4)))
        self.circles = np.array(circles)

    def cast(self, origin: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
        """Range along each world-frame angle from ``origin``; inf where nothing within max_range."""
        d = np.column_stack([np.cos(angles), np.sin(angles)])
        best = np.full(len(angles), np.inf)
        # segments: origin + t d = a + s (b - a)
        a, b = self.segments[:, :2], self.segments[:, 2:]
        e = b - a
        denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
        ao = a[None] - origin
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ao[..., 0] * e[None, :, 1] - ao[..., 1] * e[None, :, 0]) / denom
            s = (ao[..., 0] * d[:, None, 1] - ao[..., 1] * d[:, None, 0]) / denom
        t = np.where((np.abs(denom) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1), t, np.inf)
        best = np.minimum(best, t.min(axis=1))
        # circles: |origin + t d - c|^2 = r^2
        oc = self.circles[None, :, :2] - origin
        proj = d[:, None, 0] * oc[..., 0] + d[:, None, 1] * oc[..., 1]
        disc = proj ** 2 - (oc[..., 0] ** 2 + oc[..., 1] ** 2 - self.circles[None, :, 2] ** 2)
        with np.errstate(invalid="ignore"):
            t = np.where(disc >= 0, proj - np.sqrt(np.maximum(disc, 0)), np.inf)
        t = np.where(t > 0, t, np.inf)
        best = np.minimum(best, t.min(axis=1))
        best[best > max_range] = np.inf
        return best


def pillar_field(seed: int, pillars: int, max_radius: float = 0.35) -> World:
    """Round pillars scattered round the loop and no walls in range: a rock field as a 2D scanner
    sees it, where what pins a match is a few round returns, not a corridor."""
    world = World(seed, outer=(-60.0, -60.0, 80.0, 70.0), inner=(60.0, 60.0, 70.0, 65.0), pillars=0)
    rng = np.random.default_rng(seed)
    path = loop_path(400)[:, :2]
    circles = []
    while len(circles) < pillars:
        c = rng.uniform([-6.0, -6.0], [22.0, 14.0])
        if np.min(np.hypot(*(path - c).T)) > 1.0:
            circles.append((*c, rng.uniform(0.1, max_radius)))
    world.circles = np.array(circles)
    return world


#: office()'s defaults: the corridor's centre line, a rounded rectangle (x0, y0, x1, y1, corner radius),
#: and its width.
OFFICE_BOX, OFFICE_CORRIDOR = (0.0, 0.0, 40.0, 12.0, 1.0), 2.0


def office(seed: int = 0, length: float = OFFICE_BOX[2], width: float = OFFICE_BOX[3],
           corridor: float = OFFICE_CORRIDOR, room: float = 5.0, door: float = 1.0) -> World:
    """An office floor: a ring corridor ``corridor`` m wide whose centre line is the rectangle
    (0, 0)–(length, width), rooms ``room`` m deep along both long sides, each with a doorway onto the
    corridor at a seeded place, and a few seeded pieces of furniture (round) in the rooms. The
    corridor's walls are long and straight: what a map bent by a biased odometry shows."""
    rng = np.random.default_rng(seed)
    h = corridor / 2
    segs, furniture = [], []

    def box(x0, y0, x1, y1):
        c = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        segs.extend((*c[i], *c[(i + 1) % 4]) for i in range(4))

    box(h, h, length - h, width - h)                              # the block the corridor goes round
    # The corridor's outer wall on the long sides has a doorway per room; the short ends are plain.
    for y_wall, y_far in ((-h, -h - room), (width + h, width + h + room)):
        edges = np.arange(-h, length + h + 1e-9, room)
        if edges[-1] < length + h - 1e-9:
            edges = np.append(edges, length + h)
        x = edges[0]
        for a, b in zip(edges[:-1], edges[1:]):
            d = rng.uniform(a + 0.3, b - 0.3 - door)
            segs += [(x, y_wall, d, y_wall)]
            x = d + door
            segs.append((a, y_wall, a, y_far))                    # the partition between rooms
            for _ in range(2):                                    # furniture
                c = rng.uniform([a + 0.6, min(y_wall, y_far) + 0.6], [b - 0.6, max(y_wall, y_far) - 0.6])
                furniture.append((*c, rng.uniform(0.2, 0.4)))
        segs += [(x, y_wall, edges[-1], y_wall), (edges[-1], y_wall, edges[-1], y_far)]
        segs.append((edges[0], y_far, edges[-1], y_far))
    segs += [(-h, -h, -h, width + h), (length + h, -h, length + h, width + h)]
    world = World(seed, pillars=0)
    world.segments = np.array(segs, dtype=float)
    world.circles = np.array(furniture).reshape(-1, 3)
    return world


def office_loop(seed: int, laps: float = 1.05, step: float = 0.05):
    """office(seed) and a drive round its corridor (a pose every ``step`` m, a little over a lap so
    the loop closes): the path in the building's frame, the truth in the map frame, and the
    building's pose in the map. The map's frame is the first pose's; the building sits at a seeded
    angle and sub-cell offset in it, so its walls do not line up with a grid's cells (in a real
    building they never do, and walls along cell boundaries bias a grid matcher)."""
    x0, y0, x1, y1, r = OFFICE_BOX
    perimeter = 2 * (x1 - x0 - 2 * r) + 2 * (y1 - y0 - 2 * r) + 2 * math.pi * r
    path = loop_path(int(perimeter * laps / step), laps=laps, box=OFFICE_BOX)
    rng = np.random.default_rng([seed, 7])
    at = np.array([*rng.uniform(0, 0.05, 2), rng.uniform(-math.pi, math.pi)])
    building = compose(at, between(path[0], np.zeros(3)))
    return office(seed), path, np.array([compose(building, p) for p in path]), building


def office_slam(config, seed: int, bias_deg_per_m: float, scale: float, max_range: float = 30.0) -> dict:
    """``Slam2D(config)`` driven round office_loop(seed) with an odometry whose heading drifts
    ``bias_deg_per_m`` and whose distance is ``scale`` long, scored (bench/slam_bending.py's figures):
    loop closures, the trajectory's error in the start frame (mean, max) and after an SE(2) fit, the
    first node's pose, the final heading error (degrees) and the two long walls' largest deviation
    from a line over their central 30 m (``wall_deviation``); ``time`` is the SLAM's wall time, s."""
    import time

    from sojourn.plugins.evaluator.metrics import align_se2
    from sojourn.plugins.slam.scan import Scan
    from sojourn.plugins.slam.slam import Slam2D, for_files

    world, path, truth, building = office_loop(seed)
    rng = np.random.default_rng(seed)
    odom = drifting_odometry(truth, math.radians(bias_deg_per_m), scale)
    slam = Slam2D(for_files(config))
    mount = np.array([0.2, 0.0, 0.0])
    t = time.perf_counter()
    for i, (p, o) in enumerate(zip(path, odom)):
        ranges = scan_at(world, p, rng, mount=mount, sigma=0.01, max_range=max_range)
        slam.add_scan(i * 100_000_000, Scan.from_ranges(ranges, BEAMS, slam.config.scan, mount), o)
    slam.finish()
    wall_s = time.perf_counter() - t
    stamps, poses = slam.trajectory()
    truth = truth[(stamps // 100_000_000).astype(int)]
    err = np.hypot(*(poses[:, :2] - truth[:, :2]).T)
    aligned = np.hypot(*(align_se2(poses[:, :2], truth[:, :2]).apply(poses[:, :2]) - truth[:, :2]).T)
    grid = slam.build_map()
    half = OFFICE_CORRIDOR / 2
    walls = [wall_deviation(grid, building, y) for y in (half, OFFICE_BOX[3] - half)]
    return {"seed": seed, "first": poses[0], "loops": slam.stats.loop_closures, "nodes": len(slam.nodes),
            "mean": err.mean(), "max": err.max(), "aligned": aligned.mean(), "wall": max(walls),
            "heading_end": math.degrees(abs(math.remainder(poses[-1, 2] - truth[-1, 2], math.tau))), "time": wall_s}


def wall_deviation(grid, building: np.ndarray, y_wall: float, band: float = 0.6, bin_m: float = 0.5) -> float:
    """The largest deviation (m) of one of office()'s long walls from a straight line in a map: the
    map's occupied cells taken into the building's frame (``building``: its pose in the map), where
    the wall is y = ``y_wall``; per bin along its central 30 m, the occupancy-weighted mean y of the
    occupied cells within ``band``. NaN if the wall is missing from a fifth of the bins."""
    lo_x, hi_x = OFFICE_BOX[2] / 2 - 15, OFFICE_BOX[2] / 2 + 15
    rows, cols = np.nonzero(grid.logodds > 0.5)
    xy = grid.origin + (np.column_stack([cols, rows]) + 0.5) * grid.res
    c, s = math.cos(building[2]), math.sin(building[2])
    xy = (xy - building[:2]) @ np.array([[c, -s], [s, c]])
    w = grid.logodds[rows, cols]
    keep = (np.abs(xy[:, 1] - y_wall) < band) & (xy[:, 0] >= lo_x) & (xy[:, 0] <= hi_x)
    xy, w = xy[keep], w[keep]
    edges = np.arange(lo_x, hi_x + 1e-9, bin_m)
    centres, ys = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (xy[:, 0] >= lo) & (xy[:, 0] < hi)
        if m.sum() >= 3:
            centres.append(xy[m, 0] @ w[m] / w[m].sum())
            ys.append(xy[m, 1] @ w[m] / w[m].sum())
    if len(centres) < 0.8 * (len(edges) - 1):
        return math.nan
    fit = np.polyfit(centres, ys, 1)
    return float(np.max(np.abs(np.polyval(fit, centres) - ys)))


def loop_path(n: int, laps: float = 1.0, box: tuple = (0.0, 0.0, 16.0, 8.0, 1.5)) -> np.ndarray:
    """Poses (x, y, θ) around the corridor's centre line, counter-clockwise, from the start
    (x r, y 0, heading +x); one lap ends where it began. ``box`` is the rounded rectangle
    (x0, y0, x1, y1, corner radius): the ring corridor's by default, ``office``'s with its own."""
    x0, y0, x1, y1, r = box
    straight = [(x1 - x0 - 2 * r), (y1 - y0 - 2 * r)]
    arc = math.pi / 2 * r
    total = 2 * straight[0] + 2 * straight[1] + 4 * arc
    out = []
    for s in np.linspace(0, total * laps, n):
        out.append(_along(s % total, x0, y0, x1, y1, r, straight, arc))
    return np.array(out)


def _along(s, x0, y0, x1, y1, r, straight, arc):
    legs = [("line", (x0 + r, y0), 0.0, straight[0]), ("arc", (x1 - r, y0 + r), -math.pi / 2, arc),
            ("line", (x1, y0 + r), math.pi / 2, straight[1]), ("arc", (x1 - r, y1 - r), 0.0, arc),
            ("line", (x1 - r, y1), math.pi, straight[0]), ("arc", (x0 + r, y1 - r), math.pi / 2, arc),
            ("line", (x0, y1 - r), -math.pi / 2, straight[1]), ("arc", (x0 + r, y0 + r), math.pi, arc)]
    for kind, p, ang, length in legs:
        if s <= length + 1e-9:
            if kind == "line":
                return (p[0] + s * math.cos(ang), p[1] + s * math.sin(ang), ang)
            phi = ang + s / r
            return (p[0] + r * math.cos(phi), p[1] + r * math.sin(phi), phi + math.pi / 2)
        s -= length
    return _along(0.0, x0, y0, x1, y1, r, straight, arc)


def compose(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def between(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))])


def drifting_odometry(truth: np.ndarray, heading_bias: float, scale: float = 1.0) -> np.ndarray:
    """Dead reckoning of the true steps with a heading error of ``heading_bias`` rad per m and a
    distance scale: the estimate wanders off as a real odometer does, deterministically."""
    odom = [truth[0].copy()]
    for a, b in zip(truth[:-1], truth[1:]):
        step = between(a, b)
        d = math.hypot(step[0], step[1])
        step = np.array([step[0] * scale, step[1] * scale, step[2] + heading_bias * d])
        odom.append(compose(odom[-1], step))
    return np.array(odom)


BEAMS = np.linspace(-math.pi / 2, math.pi / 2, 361)   # a 180° scanner at 0.5°


def scan_at(world: World, pose: np.ndarray, rng: np.random.Generator, mount=np.array([0.2, 0.0, 0.0]),
            sigma: float = 0.01, max_range: float = 12.0) -> np.ndarray:
    sensor = compose(pose, mount)
    ranges = world.cast(sensor[:2], BEAMS + sensor[2], max_range)
    return ranges + rng.normal(0, sigma, ranges.shape) * np.isfinite(ranges)


class PlanarRover(Plugin):
    """Drives the planar world's loop in real time: scans, odom → base_link, the scanner's mount."""

    class Params(BaseModel):
        speed: float = Field(1.0, gt=0, description="m/s along the loop")
        scan_hz: float = Field(10.0, gt=0)
        heading_bias: float = Field(0.02, description="odometry heading error, rad per m")
        seed: int = 0

    outputs = {"scan": Output(LaserScan), "odom": Output(Odometry)}

    def on_start(self) -> None:
        p = self.params
        self.world = World(p.seed)
        self.path = loop_path(2000)
        self.length = float(np.sum(np.hypot(*np.diff(self.path[:, :2], axis=0).T)))
        self.odom_path = drifting_odometry(self.path, p.heading_bias)
        self.rng = np.random.default_rng(p.seed)
        self.t0 = None
        mount = RigidTransform.from_pose2d(0.2, 0.0, 0.0)
        self.send_transforms([to_msg("base_link", "laser", self.now(), mount)], static=True)
        self.every(1.0 / p.scan_hz, self.tick)

    def tick(self) -> None:
        p, stamp = self.params, self.now()
        self.t0 = stamp if self.t0 is None else self.t0
        s = min((stamp - self.t0) * 1e-9 * p.speed / self.length, 1.0)
        i = int(round(s * (len(self.path) - 1)))
        odom = self.odom_path[i]
        self.send_transforms([to_msg("odom", "base_link", stamp, RigidTransform.from_pose2d(*odom))])
        pose = Pose(position=Vector3(x=float(odom[0]), y=float(odom[1])), orientation=Quaternion.from_yaw(float(odom[2])))
        self.publish("odom", Odometry(header=Header(stamp=stamp, frame_id="odom"), child_frame_id="base_link",
                                      pose=PoseWithCovariance(pose=pose)))
        ranges = scan_at(self.world, self.path[i], self.rng)
        self.publish("scan", LaserScan(header=Header(stamp=stamp, frame_id="laser"), angle_min=float(BEAMS[0]),
                                       angle_max=float(BEAMS[-1]), angle_increment=float(BEAMS[1] - BEAMS[0]),
                                       range_min=0.1, range_max=12.0, ranges=ranges.astype(np.float32)))
