"""Ground truth of a mars_world for scoring navigation: where the rocks are, which ground cannot
be driven, how far points and straight lines are from the rocks. For benchmarks only — the
navigation itself must learn the world through its sensors, never from here.

    fp = rock_footprints(cfg)                           # x, y, radius, height, name per rock mesh
    blocked = obstacle_grid(cfg, (-30, -30), (60, 60), 0.1, climb_height_m=0.1, max_slope_deg=20)
    d = clearance_at(cfg, path_xy, climb_height_m=0.1)  # to the nearest rock too tall to climb
    segment_blocked(cfg, (0, 0), (20, 5), clearance_m=0.4, climb_height_m=0.1)

A rock blocks where its surface stands more than ``climb_height_m`` above the ground below it:
each rock triangle is cut where its height above the ground (``height_at`` at its vertices,
linear between them) crosses the climb height, and the parts above, projected to xy, are the
rock's blocked outline. So it is the mesh's own outline, concavities and all, and a rock barely
taller than the climb height blocks only round its top, where a wheel would meet it too high.
Every surface above the climb height blocks, also the underside of an overhang's slab a rover
might pass under (the navigation worlds have none).

Each function takes the world's meshes as ``meshes=`` (else it builds them, once per
configuration); a :class:`WorldTruth` keeps them and the cut outlines for many queries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from sojourn.plugins.mars_world.world import Mesh, WorldConfig, build_meshes, height_at

_CHUNK = 1_000_000  # (cell or point, triangle) pairs per vectorised step: ~120 MB of temporaries


@dataclass(frozen=True)
class RockFootprints:
    """One entry per rock mesh, in the order of ``build_meshes`` (float64 arrays, names as str)."""

    x: np.ndarray       # centre of the outline's bounding box, m
    y: np.ndarray
    radius: np.ndarray  # of the circle about (x, y) holding every vertex, m
    height: np.ndarray  # how far its highest point stands above the ground below that point, m
    name: np.ndarray

    def __len__(self) -> int:
        return len(self.x)


class WorldTruth:
    """A world's rock triangles with their heights above the ground, and per climb height the
    outline that blocks (cached): the queries of this module's functions, for many calls."""

    def __init__(self, cfg: WorldConfig, meshes: list[Mesh] | None = None):
        self.cfg = cfg
        meshes = build_meshes(cfg) if meshes is None else meshes
        self.rocks = [m for m in meshes if m.name != "ground"]
        self._tri = np.concatenate([m.vertices[m.triangles] for m in self.rocks] or [np.zeros((0, 3, 3))])
        self._rock = np.repeat(np.arange(len(self.rocks)), [len(m.triangles) for m in self.rocks]).astype(np.intp)
        x, y, z = np.moveaxis(self._tri, -1, 0)
        self._above = z - np.asarray(height_at(cfg, x, y)).reshape(z.shape)  # (T, 3): each vertex over its ground
        self._outlines: dict[float, _Outline] = {}

    def footprints(self) -> RockFootprints:
        """See :func:`rock_footprints`."""
        x, y, radius, height = (np.empty(len(self.rocks)) for _ in range(4))
        for i, m in enumerate(self.rocks):
            lo, hi = m.vertices[:, :2].min(0), m.vertices[:, :2].max(0)
            x[i], y[i] = (lo + hi) / 2
            radius[i] = np.hypot(m.vertices[:, 0] - x[i], m.vertices[:, 1] - y[i]).max()
        top = np.full(len(self.rocks), -np.inf)
        np.maximum.at(top, self._rock, self._above.max(axis=1))
        height[:] = top
        return RockFootprints(x, y, radius, height, np.array([m.name for m in self.rocks], dtype=str))

    def outline(self, climb_height_m: float) -> "_Outline":
        """The xy triangles where rock surface stands above ``climb_height_m``."""
        key = float(climb_height_m)
        if key not in self._outlines:
            self._outlines[key] = _Outline(*_cut(self._tri[..., :2], self._above - key, self._rock))
        return self._outlines[key]

    def rock_grid(self, origin_xy, size_xy, resolution: float, climb_height_m: float) -> np.ndarray:
        """bool (H, W): cells whose centre lies in a blocked outline (rows y, columns x)."""
        shape = _shape(size_xy, resolution)
        return _rasterise(self.outline(climb_height_m).tri, np.asarray(origin_xy, float), resolution, shape)

    def slope_grid(self, origin_xy, size_xy, resolution: float, baseline_m: float | None = None) -> np.ndarray:
        """float (H, W): the ground's slope in degrees at each cell centre, the mean gradient over
        ``baseline_m`` (default: one cell) by central differences of ``height_at``."""
        h, w = _shape(size_xy, resolution)
        half = (baseline_m or resolution) / 2
        x = origin_xy[0] + (np.arange(w) + 0.5) * resolution
        y = origin_xy[1] + (np.arange(h) + 0.5) * resolution
        gx, gy = np.meshgrid(x, y)  # rows y, columns x

        def z(dx: float, dy: float) -> np.ndarray:
            return np.asarray(height_at(self.cfg, gx + dx, gy + dy))

        sx = (z(half, 0) - z(-half, 0)) / (2 * half)
        sy = (z(0, half) - z(0, -half)) / (2 * half)
        return np.degrees(np.arctan(np.hypot(sx, sy)))

    def obstacle_grid(self, origin_xy, size_xy, resolution: float, climb_height_m: float, max_slope_deg: float,
                      slope_baseline_m: float | None = None) -> np.ndarray:
        """See :func:`obstacle_grid`."""
        return (self.rock_grid(origin_xy, size_xy, resolution, climb_height_m)
                | (self.slope_grid(origin_xy, size_xy, resolution, slope_baseline_m) > max_slope_deg))

    def clearance_at(self, xy_points, climb_height_m: float):
        """See :func:`clearance_at`."""
        p = np.asarray(xy_points, dtype=np.float64)
        single = p.ndim == 1
        p = np.atleast_2d(p)
        o = self.outline(climb_height_m)
        if not len(o.tri):
            out = np.full(len(p), np.inf)
            return float(out[0]) if single else out
        # The nearest outline vertex bounds the distance from above; a triangle can only be nearer
        # if its centroid is within that bound plus its own size.
        best, _ = o.vertex_tree.query(p)
        near = o.centroid_tree.query_ball_point(p, best + o.size.max())
        pi = np.repeat(np.arange(len(p)), [len(n) for n in near])
        ti = np.fromiter((t for n in near for t in n), dtype=np.intp, count=len(pi))
        keep = np.hypot(*(p[pi] - o.centroid[ti]).T) - o.size[ti] <= best[pi]
        pi, ti = pi[keep], ti[keep]
        for k in range(0, len(pi), _CHUNK):
            s = slice(k, k + _CHUNK)
            np.minimum.at(best, pi[s], _point_triangle_distance(p[pi[s]], o.tri[ti[s]], o.solid[ti[s]]))
        return float(best[0]) if single else best

    def segment_blocked(self, a, b, clearance_m: float, climb_height_m: float):
        """See :func:`segment_blocked`."""
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        single = a.ndim == 1
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        o = self.outline(climb_height_m)
        out = np.zeros(len(a), dtype=bool)
        if len(o.tri):
            for i, (p, q) in enumerate(zip(a, b)):
                rocks = np.flatnonzero(_point_segment_distance(o.rock_centre, p, q) <= clearance_m + o.rock_radius)
                if len(rocks):
                    rows = o.rows_of(rocks)
                    rows = rows[_point_segment_distance(o.centroid[rows], p, q) <= clearance_m + o.size[rows]]
                    if len(rows):
                        d = _segment_triangle_distance(p, q, o.tri[rows], o.solid[rows])
                        out[i] = bool(d.min() <= clearance_m)
        return bool(out[0]) if single else out


class _Outline:
    """Blocked xy triangles (B, 3, 2), grouped by rock, and what the queries need: each triangle's
    centroid and size (its farthest vertex from the centroid), each rock's bounding circle."""

    def __init__(self, tri: np.ndarray, rock: np.ndarray):
        order = np.argsort(rock, kind="stable")
        self.tri, self.rock = tri[order], rock[order]
        self.centroid = self.tri.mean(axis=1)
        self.size = np.hypot(*(self.tri - self.centroid[:, None]).transpose(2, 0, 1)).max(axis=1)
        self.solid = np.abs(_cross(self.tri[:, 1] - self.tri[:, 0], self.tri[:, 2] - self.tri[:, 0])) > 1e-12
        # Each rock's triangles are rows start[i]:start[i + 1].
        self.start = np.flatnonzero(np.r_[True, np.diff(self.rock) != 0, True]) if len(rock) else np.zeros(1, int)
        first = self.start[:-1]
        lo = np.minimum.reduceat(self.tri.min(axis=1), first) if len(rock) else np.zeros((0, 2))
        hi = np.maximum.reduceat(self.tri.max(axis=1), first) if len(rock) else np.zeros((0, 2))
        self.rock_centre = (lo + hi) / 2
        self.rock_radius = np.hypot(*((hi - lo) / 2).T)
        self._trees = None

    def rows_of(self, rocks: np.ndarray) -> np.ndarray:
        """The rows of these rocks' triangles; a rock is its index in ``start`` (rocks with no
        blocked triangle have none)."""
        a, b = self.start[rocks], self.start[rocks + 1]
        return np.repeat(a - np.cumsum(np.r_[0, (b - a)[:-1]]), b - a) + np.arange((b - a).sum())

    @property
    def vertex_tree(self):
        return self._build()[0]

    @property
    def centroid_tree(self):
        return self._build()[1]

    def _build(self):
        if self._trees is None:
            # Imported here: the package imports this module, and every sensor the package.
            from scipy.spatial import cKDTree

            self._trees = (cKDTree(self.tri.reshape(-1, 2)), cKDTree(self.centroid))
        return self._trees


def _cut(xy: np.ndarray, s: np.ndarray, rock: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The parts of triangles (T, 3, 2) where the linear function with vertex values s (T, 3) is
    positive, as triangles: whole, a corner (one vertex above), or a quad split in two (two above)."""
    above = s > 0
    n = above.sum(axis=1)
    parts, rocks = [xy[n == 3]], [rock[n == 3]]
    for count in (1, 2):
        m = n == count
        if not m.any():
            continue
        # Turn each triangle so that its odd vertex (the one on its own side) comes first.
        odd = np.argmax(above[m], axis=1) if count == 1 else np.argmin(above[m], axis=1)
        order = (odd[:, None] + np.arange(3)) % 3
        p = np.take_along_axis(xy[m], order[..., None], axis=1)
        v = np.take_along_axis(s[m], order, axis=1)
        p01 = p[:, 0] + (v[:, 0] / (v[:, 0] - v[:, 1]))[:, None] * (p[:, 1] - p[:, 0])
        p02 = p[:, 0] + (v[:, 0] / (v[:, 0] - v[:, 2]))[:, None] * (p[:, 2] - p[:, 0])
        if count == 1:
            parts.append(np.stack([p[:, 0], p01, p02], axis=1))
            rocks.append(rock[m])
        else:
            parts += [np.stack([p01, p[:, 1], p[:, 2]], axis=1), np.stack([p01, p[:, 2], p02], axis=1)]
            rocks += [rock[m], rock[m]]
    return np.concatenate(parts), np.concatenate(rocks)


def _shape(size_xy, resolution: float) -> tuple[int, int]:
    if resolution <= 0:
        raise ValueError("resolution must be positive")
    return tuple(max(1, math.ceil(s / resolution - 1e-9)) for s in (size_xy[1], size_xy[0]))  # rows y, cols x


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _rasterise(tri: np.ndarray, origin: np.ndarray, res: float, shape: tuple[int, int]) -> np.ndarray:
    """bool (H, W): cells whose centre is inside (or on the edge of) any triangle (B, 3, 2)."""
    h, w = shape
    grid = np.zeros(shape, dtype=bool)
    lo, hi = (tri.min(axis=1) - origin) / res - 0.5, (tri.max(axis=1) - origin) / res - 0.5
    c0, r0 = np.maximum(np.ceil(lo), 0).astype(np.int64).T
    c1, r1 = np.minimum(np.floor(hi), (w - 1, h - 1)).astype(np.int64).T
    nc, nr = c1 - c0 + 1, r1 - r0 + 1
    keep = np.flatnonzero((nc > 0) & (nr > 0))
    counts = (nc * nr)[keep]
    ends = np.cumsum(counts)
    start = 0
    while start < len(keep):
        stop = int(np.searchsorted(ends, (ends[start - 1] if start else 0) + _CHUNK, side="right"))
        stop = max(stop, start + 1)
        t, cnt = keep[start:stop], counts[start:stop]
        k = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        t = np.repeat(t, cnt)
        col, row = c0[t] + k % nc[t], r0[t] + k // nc[t]
        p = origin + (np.column_stack([col, row]) + 0.5) * res
        a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
        e = np.stack([_cross(b - a, p - a), _cross(c - b, p - b), _cross(a - c, p - c)])
        inside = (e >= 0).all(axis=0) | (e <= 0).all(axis=0)
        grid[row[inside], col[inside]] = True
        start = stop
    return grid


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances from points p (..., 2) to segments a–b (broadcast)."""
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0, 1)
    return np.hypot(*np.moveaxis(a + t[..., None] * ab - p, -1, 0))


def _inside(p: np.ndarray, tri: np.ndarray, solid: np.ndarray) -> np.ndarray:
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e = np.stack([_cross(b - a, p - a), _cross(c - b, p - b), _cross(a - c, p - c)])
    return solid & ((e >= 0).all(axis=0) | (e <= 0).all(axis=0))


def _point_triangle_distance(p: np.ndarray, tri: np.ndarray, solid: np.ndarray) -> np.ndarray:
    """Distances from points (N, 2) to triangles (N, 3, 2), 0 inside."""
    d = np.min([_point_segment_distance(p, tri[:, i], tri[:, (i + 1) % 3]) for i in range(3)], axis=0)
    return np.where(_inside(p, tri, solid), 0.0, d)


def _segment_triangle_distance(p: np.ndarray, q: np.ndarray, tri: np.ndarray, solid: np.ndarray) -> np.ndarray:
    """Distances from the segment p–q to triangles (N, 3, 2): 0 where it touches one. Otherwise
    the nearest pair of points is an end of one segment against the other."""
    n = len(tri)
    pp, qq = np.broadcast_to(p, (n, 2)), np.broadcast_to(q, (n, 2))
    d = np.minimum(_point_triangle_distance(pp, tri, solid), _point_triangle_distance(qq, tri, solid))
    for i in range(3):
        a, b = tri[:, i], tri[:, (i + 1) % 3]
        d = np.minimum(d, np.minimum(_point_segment_distance(a, pp, qq), _point_segment_distance(b, pp, qq)))
        # A crossing of the segment and this edge: each one's ends on opposite sides of the other.
        # Collinear ones (both ends of the edge on the line) meet only if an end lies on the
        # other, which the end distances above already say.
        s1, s2 = _cross(q - p, a - p), _cross(q - p, b - p)
        s3, s4 = _cross(b - a, pp - a), _cross(b - a, qq - a)
        d = np.where((s1 * s2 <= 0) & (s3 * s4 <= 0) & ~((s1 == 0) & (s2 == 0)), 0.0, d)
    return d


@lru_cache(maxsize=4)
def _truth_for(cfg_json: str) -> WorldTruth:
    return WorldTruth(WorldConfig.model_validate_json(cfg_json))


def _truth(cfg: WorldConfig, meshes: list[Mesh] | None) -> WorldTruth:
    return _truth_for(cfg.model_dump_json()) if meshes is None else WorldTruth(cfg, meshes)


def rock_footprints(cfg: WorldConfig, meshes: list[Mesh] | None = None) -> RockFootprints:
    """Centre, radius, height above the ground and name of every rock mesh."""
    return _truth(cfg, meshes).footprints()


def obstacle_grid(cfg: WorldConfig, origin_xy, size_xy, resolution: float, climb_height_m: float,
                  max_slope_deg: float, meshes: list[Mesh] | None = None,
                  slope_baseline_m: float | None = None) -> np.ndarray:
    """bool (H, W), H = ⌈size_y/res⌉ rows of y and W = ⌈size_x/res⌉ columns of x, as a ROS
    OccupancyGrid: cell (row, col) covers x ∈ origin_x + [col, col+1)·res, y ∈ origin_y +
    [row, row+1)·res. True where the ground cannot be driven: the cell's centre is in a rock's
    outline above ``climb_height_m`` (see the module), or the ground's slope there (mean gradient
    over ``slope_baseline_m``, default one cell) exceeds ``max_slope_deg``."""
    return _truth(cfg, meshes).obstacle_grid(origin_xy, size_xy, resolution, climb_height_m, max_slope_deg,
                                             slope_baseline_m)


def clearance_at(cfg: WorldConfig, xy_points, climb_height_m: float, meshes: list[Mesh] | None = None):
    """Distance from each point (N, 2) (or one, (2,): a float) to the nearest rock outline above
    ``climb_height_m``, 0 inside one; inf where no rock is that tall. Exact to the mesh."""
    return _truth(cfg, meshes).clearance_at(xy_points, climb_height_m)


def segment_blocked(cfg: WorldConfig, a, b, clearance_m: float, climb_height_m: float,
                    meshes: list[Mesh] | None = None):
    """Whether the straight line from a to b (points (2,), or (N, 2) for N lines) passes within
    ``clearance_m`` (inclusive) of a rock outline above ``climb_height_m``."""
    return _truth(cfg, meshes).segment_blocked(a, b, clearance_m, climb_height_m)
