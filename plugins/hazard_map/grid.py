"""Stage 2: the rolling grid that fuses the frames' terrain layers and the LiDAR's hits, and turns
them into costs (lethal cells, inflation by the rover's footprint, soft costs for slope and roughness).

    grid = HazardGrid(GridGeometry.centred(x, y, 60, 0.1), CostConfig())
    grid.insert_terrain(layers)                 # a depth frame's layers (terrain.analyse)
    grid.insert_scan(origin_xy, hits_xy, ends_xy)  # a LiDAR scan in the grid's frame
    grid.follow(x, y)                           # keep the window round the rover
    grid.reanchor(jump)                         # the SLAM's estimate jumped: move what was seen with it
    costs = grid.costs()                        # int8, the cost map's convention (navigation.costmap)

Fusion keeps, per cell, the layers of the nearest view so far (a closer look at a rock is better
than a far one: depth noise grows with the square of the range); a cell is judged lethal only from
a view within ``trusted_range_m``. The LiDAR sees only what reaches its scan plane (about 0.29 m above
the ground here): a hit is lethal unless the depth camera saw that cell as smooth ground from close
by — the scan plane meeting rising ground is a slope, which the terrain layers judge.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy import ndimage

from sojourn.core.transforms import RigidTransform
from sojourn.plugins.hazard_map.terrain import TerrainLayers
from sojourn.plugins.navigation.costmap import INSCRIBED, LETHAL, MAX_TRAVERSABLE, UNKNOWN, GridGeometry


class CostConfig(BaseModel):
    """What the rover can drive over and how far to keep from what it cannot. The limits are
    measured with rover.urdf in DART (bench/climb.py, docs/navigation.md), not guessed."""

    model_config = ConfigDict(extra="forbid")

    max_height_m: float = Field(0.07, gt=0, description="a cell higher than this above the local ground is "
                                "lethal. bench/climb.py: a rock under one side's wheels goes over up to 0.075 m, "
                                "one straddled up to 0.10 m (the belly is 0.115 m up); a rover cannot choose "
                                "which, so the lower")
    max_step_m: float = Field(0.06, gt=0, description="a height difference between neighbouring cells (0.1 m "
                              "apart, on the elevation smoothed over 3 × 3) beyond this is lethal: a rock's "
                              "steep flank. A vertical ledge stops the wheels from 0.05 m (bench/climb.py); "
                              "the worlds have none, and the smoothing spreads a ledge over two cells")
    max_slope_deg: float = Field(20.0, gt=0, lt=90, description="a ground plane steeper than this is lethal. "
                                 "bench/climb.py: the rover climbs 35° with ODE contacts, 25° with Bullet's (the "
                                 "navigation worlds'), crosses 40°")
    trusted_range_m: float = Field(5.0, gt=0, description="a cell is judged lethal only from a view this close "
                                   "(further, the depth noise makes false steps); further hazards get a soft cost")
    far_hazard_cost: int = Field(60, ge=0, le=MAX_TRAVERSABLE, description="cost of a cell that looks lethal "
                                 "from beyond the trusted range")
    robot_radius_m: float = Field(0.36, gt=0, description="radius of the circle the rover sweeps turning on "
                                  "the spot (rover.urdf: wheels' outer corners at 0.29 m ahead, 0.22 m aside): "
                                  "cells this close to a lethal one are INSCRIBED")
    inflation_radius_m: float = Field(1.2, ge=0, description="beyond the robot radius costs decay to zero at "
                                      "this distance from a lethal cell")
    cost_scaling: float = Field(4.0, gt=0, description="1/m: exponential decay of the inflated cost (Nav2's "
                                "cost_scaling_factor)")
    slope_cost: float = Field(40.0, ge=0, le=MAX_TRAVERSABLE, description="cost added at max_slope_deg, "
                              "growing with the square of the slope below it")
    roughness_cost: float = Field(30.0, ge=0, le=MAX_TRAVERSABLE, description="cost added at a roughness of "
                                  "half max_height_m")
    lidar_hits_lethal: int = Field(2, ge=1, description="a cell's LiDAR evidence (+2 a hit, -1 a beam through "
                                   "it) from which it is lethal")
    lidar_trusted_m: float = Field(5.0, gt=0, description="LiDAR hits further than this give a soft cost "
                                   "(far_hazard_cost), not a lethal cell: a scan plane pitched down by 2° with the "
                                   "rover meets flat ground 8 m ahead")


class HazardGrid:
    """Layers in float32 (NaN unseen), LiDAR evidence in int8, all on one axis-aligned geometry."""

    LAYERS = ("height", "step", "slope", "roughness", "range_m")

    def __init__(self, geometry: GridGeometry, cfg: CostConfig):
        self.geometry, self.cfg = geometry, cfg
        self.layers = {name: np.full(geometry.shape, np.nan, np.float32) for name in self.LAYERS}
        self.lidar = np.zeros(geometry.shape, np.int8)       # evidence from hits within lidar_trusted_m
        self.lidar_far = np.zeros(geometry.shape, np.int8)   # ... and from further ones

    # -- input ---------------------------------------------------------------------------------
    def insert_terrain(self, t: TerrainLayers) -> int:
        """Fuse a frame's layers; returns how many cells it updated."""
        h, w = t.height.shape
        g = self.geometry
        r0, r1 = max(t.r0, 0), min(t.r0 + h, g.height)
        c0, c1 = max(t.c0, 0), min(t.c0 + w, g.width)
        if r0 >= r1 or c0 >= c1:
            return 0
        src = (slice(r0 - t.r0, r1 - t.r0), slice(c0 - t.c0, c1 - t.c0))
        dst = (slice(r0, r1), slice(c0, c1))
        new_range = t.range_m[src]
        old_range = self.layers["range_m"][dst]
        # A nearer view wins; so does a similar one (half a metre further), which keeps the map
        # current where the rover looks again from about as far.
        take = t.seen[src] & np.isfinite(t.height[src]) & ~(new_range > np.nan_to_num(old_range, nan=np.inf) + 0.5)
        for name, values in (("height", t.height), ("step", t.step), ("slope", t.slope),
                             ("roughness", t.roughness), ("range_m", t.range_m)):
            layer = self.layers[name][dst]
            layer[take] = values[src][take]
        return int(take.sum())

    def insert_scan(self, origin_xy, hits_xy: np.ndarray, ends_xy: np.ndarray) -> None:
        """A LiDAR scan in the grid's frame: ``hits_xy`` the returns, ``ends_xy`` where each beam's free
        stretch ends (short of its return, or at the range limit for a beam without one)."""
        g = self.geometry
        ends = np.asarray(ends_xy, dtype=np.float64).reshape(-1, 2)
        if len(ends):
            # Sample every beam at half a cell; the cells passed through lose evidence.
            length = np.hypot(ends[:, 0] - origin_xy[0], ends[:, 1] - origin_xy[1])
            steps = np.maximum((length / (g.resolution / 2)).astype(np.int64), 1)
            beam = np.repeat(np.arange(len(ends)), steps)
            offset = np.arange(steps.sum()) - np.repeat(np.cumsum(steps) - steps, steps)
            t = (offset + 0.5) / np.repeat(steps, steps)
            x = origin_xy[0] + t * (ends[beam, 0] - origin_xy[0])
            y = origin_xy[1] + t * (ends[beam, 1] - origin_xy[1])
            flat = self._flat(x, y)
            passed = np.zeros(g.height * g.width, bool)
            passed[flat] = True
            for evidence in (self.lidar, self.lidar_far):
                flat_evidence = evidence.reshape(-1)
                flat_evidence[passed] = np.maximum(flat_evidence[passed] - 1, 0)
        hits = np.asarray(hits_xy, dtype=np.float64).reshape(-1, 2)
        near = np.hypot(hits[:, 0] - origin_xy[0], hits[:, 1] - origin_xy[1]) <= self.cfg.lidar_trusted_m
        for evidence, chosen in ((self.lidar, hits[near]), (self.lidar_far, hits[~near])):
            if len(chosen):
                flat = np.unique(self._flat(chosen[:, 0], chosen[:, 1]))
                flat_evidence = evidence.reshape(-1)
                flat_evidence[flat] = np.minimum(flat_evidence[flat] + 2, 6)

    def _flat(self, x, y) -> np.ndarray:
        row, col = self.geometry.to_cell(x, y)
        inside = self.geometry.contains(row, col)
        return (row[inside] * self.geometry.width + col[inside]).astype(np.int64)

    # -- keeping the window where the rover is -----------------------------------------------------
    def follow(self, x: float, y: float, margin: float = 0.25) -> bool:
        """Re-centre the window on (x, y) once the rover is more than ``margin`` of its size from the
        centre; what leaves the window is forgotten. Returns whether it moved."""
        g = self.geometry
        cx = g.origin_x + g.width * g.resolution / 2
        cy = g.origin_y + g.height * g.resolution / 2
        if max(abs(x - cx), abs(y - cy)) <= margin * g.width * g.resolution:
            return False
        new = GridGeometry.centred(x, y, g.width * g.resolution, g.resolution)
        dc = int(round((new.origin_x - g.origin_x) / g.resolution))
        dr = int(round((new.origin_y - g.origin_y) / g.resolution))
        self.layers = {k: _shifted(v, dr, dc, np.nan) for k, v in self.layers.items()}
        self.lidar, self.lidar_far = _shifted(self.lidar, dr, dc, 0), _shifted(self.lidar_far, dr, dc, 0)
        self.geometry = GridGeometry(g.resolution, g.width, g.height, g.origin_x + dc * g.resolution,
                                     g.origin_y + dr * g.resolution)
        return True

    def reanchor(self, jump: RigidTransform) -> None:
        """Move everything seen by ``jump`` (new map ← old map, planar): after a loop closure the
        hazards seen lately were placed from the pose that has just been corrected."""
        g = self.geometry
        # For each cell of the new grid, the old cell it comes from: old = jump⁻¹ · new.
        inv = jump.inverse().as_matrix()
        a = inv[:2, :2]
        # In (row, col) index space: p = origin + (idx + 0.5)·res, with x ↔ col and y ↔ row.
        swap = np.array([[0, 1], [1, 0]])
        m = swap @ a @ swap
        origin = np.array([g.origin_y, g.origin_x])
        t_xy = inv[:2, 3]
        t = swap @ t_xy
        # old_idx = (m · (origin + (new_idx + .5)·res) + t - origin) / res - .5
        offset = (m @ (origin + 0.5 * g.resolution) + t - origin) / g.resolution - 0.5
        self.layers = {k: ndimage.affine_transform(v, m, offset=offset, order=0, mode="constant", cval=np.nan)
                       for k, v in self.layers.items()}
        self.lidar, self.lidar_far = (ndimage.affine_transform(e, m, offset=offset, order=0, mode="constant", cval=0)
                                      for e in (self.lidar, self.lidar_far))

    # -- output --------------------------------------------------------------------------------
    def _ground_and_looks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(seen near, looks lethal, seen near as drivable ground) per cell."""
        c, L = self.cfg, self.layers
        near = L["range_m"] <= c.trusted_range_m          # NaN compares False: unseen is not near
        with np.errstate(invalid="ignore"):
            looks = (L["height"] > c.max_height_m) | (L["step"] > c.max_step_m) | (L["slope"] > c.max_slope_deg)
        return near, looks, near & ~looks & np.isfinite(L["height"])

    def lethal(self) -> np.ndarray:
        near, looks, ground = self._ground_and_looks()
        return (near & looks) | ((self.lidar >= self.cfg.lidar_hits_lethal) & ~ground)

    def costs(self) -> np.ndarray:
        """The cost map (int8, navigation.costmap's convention)."""
        c, L, res = self.cfg, self.layers, self.geometry.resolution
        near, looks, ground = self._ground_and_looks()
        lethal = (near & looks) | ((self.lidar >= c.lidar_hits_lethal) & ~ground)
        seen = np.isfinite(L["height"])
        costs = np.full(self.geometry.shape, UNKNOWN, np.int16)
        slope = np.nan_to_num(L["slope"], nan=0.0) / c.max_slope_deg
        rough = np.nan_to_num(L["roughness"], nan=0.0) / (0.5 * c.max_height_m)
        soft = c.slope_cost * np.minimum(slope, 1.0) ** 2 + c.roughness_cost * np.minimum(rough, 1.0)
        # What looks lethal from afar (the camera beyond its trusted range, the LiDAR beyond its):
        # worth a detour, not yet a wall.
        far = (seen & ~near & looks) | ((self.lidar_far >= c.lidar_hits_lethal) & ~ground)
        soft = np.where(far, np.maximum(soft, c.far_hazard_cost), soft)
        costs[seen] = np.clip(np.round(soft[seen]), 0, MAX_TRAVERSABLE)
        costs[far & ~seen] = c.far_hazard_cost
        if lethal.any():
            dist = ndimage.distance_transform_edt(~lethal) * res
            decay = MAX_TRAVERSABLE * np.exp(-c.cost_scaling * (dist - c.robot_radius_m))
            inflated = np.where(dist <= c.inflation_radius_m, np.round(decay), 0).astype(np.int16)
            costs = np.where(inflated > 0, np.maximum(costs, inflated), costs)
            costs[dist <= c.robot_radius_m] = INSCRIBED
            costs[lethal] = LETHAL
        return costs.astype(np.int8)

    def layer_arrays(self) -> dict[str, np.ndarray]:
        return {k: v for k, v in self.layers.items() if k != "range_m"}


def _shifted(a: np.ndarray, dr: int, dc: int, fill) -> np.ndarray:
    """``a`` seen from a window moved by (dr, dc) cells: out[r, c] = a[r + dr, c + dc]."""
    out = np.full_like(a, fill)
    h, w = a.shape
    rs, re = max(0, -dr), min(h, h - dr)
    cs, ce = max(0, -dc), min(w, w - dc)
    if rs < re and cs < ce:
        out[rs:re, cs:ce] = a[rs + dr:re + dr, cs + dc:ce + dc]
    return out
