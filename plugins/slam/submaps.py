"""Submaps: small probability grids built from a run of consecutive scans (Hess et al. §IV-A).

Two submaps are active at a time: every scan goes into both, a new one starts every
``scans_per_submap`` scans, and a submap is finished when it holds twice that many. Scans are
matched against the older active submap, which is the more complete one, so a fresh submap is
never the only reference. A finished submap no longer changes: its grid serves loop closure.
Each submap's grid lives in the local SLAM frame; the pose graph corrects it as a rigid whole
through the node it started at.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from pydantic import Field

from sojourn.core.params import Settings

from sojourn.plugins.slam.grid import GridConfig, ProbabilityGrid
from sojourn.plugins.slam.lines import LineMap, LineMatchConfig
from sojourn.plugins.slam.matching import BranchAndBound, MatchField, transform
from sojourn.plugins.slam.scan import voxel_filter


class SubmapConfig(Settings):
    scans_per_submap: int = Field(25, ge=2, description="a new submap starts every this many scans; a submap "
                                  "is finished at twice this many")
    grid: GridConfig = Field(default_factory=GridConfig, description="resolution and hit/miss model of the submaps")


@dataclass
class Submap:
    index: int
    origin_node: int
    origin_local: np.ndarray             # local pose (x, y, θ) of its first node
    grid: ProbabilityGrid
    nodes: list[int] = field(default_factory=list)
    finished: bool = False
    _field: MatchField | None = None
    _field_blur: float = -1.0
    _bnb: BranchAndBound | None = None
    _returns: list[np.ndarray] = field(default_factory=list)
    _lines: LineMap | None = None

    def insert(self, node: int, local_pose: np.ndarray, hits: np.ndarray, misses: np.ndarray,
               origin: np.ndarray) -> None:
        returns = transform(local_pose, hits)
        self.grid.insert(transform(local_pose, origin[None])[0], returns, transform(local_pose, misses))
        self._returns.append(returns)
        self.nodes.append(node)
        self._field = self._lines = None

    def line_map(self, config: LineMatchConfig) -> LineMap:
        """The submap's returns with their lines, for point-to-line refinement (lines.py)."""
        if self._lines is None or self._lines.config != config:
            returns = np.vstack(self._returns) if self._returns else np.zeros((0, 2))
            self._lines = LineMap(voxel_filter(returns, config.voxel), config)
        return self._lines

    def field(self, blur_sigma: float) -> MatchField:
        if self._field is None or self._field_blur != blur_sigma:
            self._field, self._field_blur = MatchField(self.grid, blur_sigma), blur_sigma
        return self._field

    def branch_and_bound(self, blur_sigma: float, depth: int, window_cells: int) -> BranchAndBound:
        """The loop-closure search structure, built once the submap is finished."""
        b = self._bnb
        if b is None or b.depth != depth or b.window_cells < window_cells:
            self._bnb = BranchAndBound(self.field(blur_sigma), depth, window_cells)
        return self._bnb


class Submaps:
    def __init__(self, config: SubmapConfig):
        self.config = config
        self.all: list[Submap] = []
        self.active: list[Submap] = []

    def matching_submap(self) -> Submap | None:
        """The submap a new scan is matched against: the oldest active one, if it has a scan."""
        return self.active[0] if self.active and self.active[0].nodes else None

    def insert(self, node: int, local_pose: np.ndarray, hits: np.ndarray, misses: np.ndarray,
               origin: np.ndarray) -> None:
        n = self.config.scans_per_submap
        if not self.active or len(self.active[-1].nodes) >= n:
            self._start(node, local_pose)
        for submap in self.active:
            submap.insert(node, local_pose, hits, misses, origin)
        if len(self.active[0].nodes) >= 2 * n:
            self.active.pop(0).finished = True

    def _start(self, node: int, local_pose: np.ndarray) -> None:
        submap = Submap(len(self.all), node, local_pose.copy(), ProbabilityGrid(self.config.grid))
        self.all.append(submap)
        self.active.append(submap)


def assemble(submaps: list[Submap], corrections: list[np.ndarray], config: GridConfig) -> ProbabilityGrid:
    """The map: every submap's grid moved by its correction (local → map) and resampled onto one
    grid; a cell's log-odds is the mean over the submaps that observed it (each scan lives in two
    submaps, so a sum would count it twice). Costs one image warp per submap, however long the run."""
    out = ProbabilityGrid(config)
    parts = []
    for submap, correction in zip(submaps, corrections):
        g = submap.grid.cropped()
        if g.logodds.size == 0:
            continue
        h, w = g.shape
        corners = g.origin + np.array([[0, 0], [w, 0], [0, h], [w, h]]) * g.res
        parts.append((g, correction, transform(correction, corners)))
    if not parts:
        return out
    lo = np.min([c.min(0) for _, _, c in parts], axis=0)
    hi = np.max([c.max(0) for _, _, c in parts], axis=0)
    out.origin = np.floor(lo / out.res) * out.res
    size = np.ceil((hi - out.origin) / out.res).astype(int) + 1
    total = np.zeros((size[1], size[0]), np.float32)
    count = np.zeros_like(total)
    for g, correction, _ in parts:
        # Inverse map: output pixel (col, row) → map point → the submap's local point → its pixel.
        c, s = np.cos(correction[2]), np.sin(correction[2])
        rot_inv = np.array([[c, s], [-s, c]])
        a = rot_inv * (out.res / g.res)
        b = rot_inv @ (out.origin + 0.5 * out.res - correction[:2]) / g.res - g.origin / g.res - 0.5
        m = np.hstack([a, b[:, None]]).astype(np.float64)
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        lo_w = cv2.warpAffine(g.logodds, m, (size[0], size[1]), flags=flags, borderValue=0)
        kn_w = cv2.warpAffine(g.known.astype(np.float32), m, (size[0], size[1]), flags=flags, borderValue=0)
        seen = kn_w > 0.5
        total[seen] += lo_w[seen] / kn_w[seen]      # undo the blend with unknown (0) neighbours
        count[seen] += 1
    out.known = count > 0
    out.logodds = np.where(out.known, total / np.maximum(count, 1), 0).astype(np.float32)
    return out
