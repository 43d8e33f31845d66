"""Stage 1: one depth frame's points → the terrain's geometry per cell (height, step, slope, roughness).

Every layer is computed within one frame, never across frames: the rover's attitude is not in its
planar estimate (map → base_link is x, y, yaw), so two frames taken a few degrees apart in pitch
disagree by decimetres on absolute height at a few metres' range, while within a frame the geometry
is consistent. What is fused later (``grid``) are these frame-relative measures.

    cells = bin_points(points_xyz, geometry)            # mean height per cell, in a bounding window
    layers = analyse(cells, cfg)                         # height above the local plane, step, slope, roughness

The local ground is a least-squares plane fitted over the rover's footprint around each cell
(a window of ``footprint_m``), with the cells that stick out of a first fit left out of a second
(a rock inside the window would otherwise tilt and lift the plane). The slope is that plane's;
roughness its RMS residual; the height a cell's mean above it; the step the largest height
difference to one of its eight neighbours, on the elevation smoothed over 3 × 3 cells against the
depth noise (σ grows with the square of the range: 4 cm per point at 4 m for a D435).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy import ndimage

from sojourn.plugins.navigation.costmap import GridGeometry


class TerrainConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    footprint_m: float = Field(0.6, gt=0, description="side of the window the local ground plane is fitted "
                               "over: about the rover's wheelbase, the length over which it feels a slope")
    min_points: int = Field(2, ge=1, description="points a cell needs in a frame to count as seen")
    min_coverage: float = Field(0.3, gt=0, le=1, description="share of a window's cells that must be seen for "
                                "its plane to be fitted (fewer: slope and height unknown there)")
    outlier_m: float = Field(0.06, gt=0, description="cells further above the first plane fit are left out "
                             "of the second: what sticks out is not ground")


@dataclass(frozen=True)
class Cells:
    """Mean height and point count per cell of a window of the grid: rows r0…r0+H, cols c0…c0+W."""

    r0: int
    c0: int
    z: np.ndarray        # float32 (H, W), NaN where unseen
    count: np.ndarray    # int32 (H, W)
    range_m: np.ndarray  # float32 (H, W): mean horizontal distance of the cell's points from the sensor


@dataclass(frozen=True)
class TerrainLayers:
    r0: int
    c0: int
    height: np.ndarray     # above the local plane, m
    step: np.ndarray       # to the highest/lowest neighbour, m
    slope: np.ndarray      # of the local plane, degrees
    roughness: np.ndarray  # RMS residual of the plane, m
    range_m: np.ndarray    # distance seen from, m
    seen: np.ndarray       # bool


def bin_points(points: np.ndarray, sensor_xy: tuple[float, float], geometry: GridGeometry,
               max_range: float, min_points: int = 1) -> Cells | None:
    """Points (N × 3, in the grid's frame) within ``max_range`` of the sensor, binned into cells."""
    points = points[np.isfinite(points).all(axis=1)]
    d = np.hypot(points[:, 0] - sensor_xy[0], points[:, 1] - sensor_xy[1])
    keep = d <= max_range
    points, d = points[keep], d[keep]
    row, col = geometry.to_cell(points[:, 0], points[:, 1])
    inside = geometry.contains(row, col)
    row, col, z, d = row[inside], col[inside], points[inside, 2], d[inside]
    if len(z) == 0:
        return None
    r0, c0 = int(row.min()), int(col.min())
    h, w = int(row.max()) - r0 + 1, int(col.max()) - c0 + 1
    flat = (row - r0) * w + (col - c0)
    count = np.bincount(flat, minlength=h * w)
    zsum = np.bincount(flat, weights=z, minlength=h * w)
    dsum = np.bincount(flat, weights=d, minlength=h * w)
    with np.errstate(invalid="ignore", divide="ignore"):
        zmean = np.where(count >= min_points, zsum / count, np.nan)
        dmean = np.where(count >= min_points, dsum / count, np.nan)
    return Cells(r0, c0, zmean.reshape(h, w).astype(np.float32), count.reshape(h, w).astype(np.int32),
                 dmean.reshape(h, w).astype(np.float32))


def _window_sums(values: np.ndarray, size: int) -> np.ndarray:
    # uniform_filter gives the mean over the window; times its area, the sum. Constant zero padding:
    # cells beyond the window's edge are unseen, which is what zero weight says.
    return ndimage.uniform_filter(values, size=size, mode="constant", cval=0.0) * (size * size)


def _fit_planes(z: np.ndarray, weight: np.ndarray, size: int):
    """Per cell, the plane z = a·u + b·v + c (u, v in cells from the window's centre) fitted by weighted
    least squares over the window; returns a, b, c, the weight sum and the mean squared residual."""
    h, w = z.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    zw = np.where(weight > 0, z, 0.0)
    s = {name: _window_sums(arr * weight, size) for name, arr in
         (("1", np.ones_like(zw)), ("u", u), ("v", v), ("uu", u * u), ("uv", u * v), ("vv", v * v),
          ("z", zw), ("uz", u * zw), ("vz", v * zw), ("zz", zw * zw))}
    n = s["1"]
    safe = np.maximum(n, 1e-9)
    # Moments about each window's own centre (u0, v0) = the cell: shift the raw sums.
    mu, mv = s["u"] / safe, s["v"] / safe
    suu = s["uu"] / safe - mu * mu
    suv = s["uv"] / safe - mu * mv
    svv = s["vv"] / safe - mv * mv
    mz = s["z"] / safe
    suz = s["uz"] / safe - mu * mz
    svz = s["vz"] / safe - mv * mz
    det = suu * svv - suv * suv
    ok = det > 1e-6
    det = np.where(ok, det, 1.0)
    a = np.where(ok, (svv * suz - suv * svz) / det, 0.0)
    b = np.where(ok, (suu * svz - suv * suz) / det, 0.0)
    c = mz + a * (u - mu) + b * (v - mv)        # the plane at the cell itself
    szz = s["zz"] / safe - mz * mz
    mse = np.maximum(szz - a * suz - b * svz, 0.0)
    return a, b, c, n, mse, ok


def analyse(cells: Cells, geometry: GridGeometry, cfg: TerrainConfig) -> TerrainLayers:
    """The four layers over the cells' window; unseen cells and cells without a plane are NaN."""
    res = geometry.resolution
    size = max(3, int(round(cfg.footprint_m / res)) | 1)     # odd, so the window centres on a cell
    seen = np.isfinite(cells.z) & (cells.count >= cfg.min_points)
    z = np.where(seen, cells.z, 0.0).astype(np.float64)
    weight = seen.astype(np.float64)
    a, b, c, n, _, ok = _fit_planes(z, weight, size)
    # Second fit without what sticks out of the first (rocks), so they do not lift the ground.
    inlier = seen & ((z - c) <= cfg.outlier_m)
    a, b, c, n, mse, ok = _fit_planes(z, inlier.astype(np.float64), size)
    planar = ok & (n >= cfg.min_coverage * size * size) & seen
    nan = np.float32(np.nan)
    slope = np.where(planar, np.degrees(np.arctan(np.hypot(a, b) / res)), nan).astype(np.float32)
    height = np.where(planar, z - c, nan).astype(np.float32)
    roughness = np.where(planar, np.sqrt(mse), nan).astype(np.float32)
    # Step: on the elevation smoothed over the seen 3 × 3 neighbourhood (noise), the largest
    # difference to a seen neighbour.
    k = np.ones((3, 3))
    wsum = ndimage.convolve(weight, k, mode="constant")
    smooth = np.where(wsum > 0, ndimage.convolve(z * weight, k, mode="constant") / np.maximum(wsum, 1e-9), np.nan)
    step = np.zeros_like(smooth)
    padded = np.pad(smooth, 1, constant_values=np.nan)
    h, w = smooth.shape
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                nb = padded[1 + dr:1 + dr + h, 1 + dc:1 + dc + w]
                diff = np.abs(smooth - nb)
                step = np.fmax(step, np.where(np.isfinite(diff), diff, 0.0))
    step = np.where(seen, step, nan).astype(np.float32)
    return TerrainLayers(cells.r0, cells.c0, height, step, slope, roughness, cells.range_m, seen)
