"""Maps on disk: ROS map_server's PGM + YAML.

map_server format (http://wiki.ros.org/map_server): an 8-bit PGM whose first row is the map's
top (highest y), and a YAML with image, resolution, origin [x, y, yaw] of the lower-left pixel,
negate, occupied_thresh and free_thresh. Written in "trinary" mode: 0 (black) occupied, 254
free, 205 unknown, as map_saver does.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

OCCUPIED, FREE, UNKNOWN = 0, 254, 205


def write_map(path_stem: str | Path, occupancy: np.ndarray, resolution: float, origin: tuple[float, float],
              occupied_thresh: float = 0.65, free_thresh: float = 0.196) -> tuple[Path, Path]:
    """Write ``<stem>.pgm`` and ``<stem>.yaml`` from an OccupancyGrid-style int8 array
    (row 0 at the lowest y; 0–100 percent, -1 unknown). Returns the two paths."""
    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    occ = np.asarray(occupancy)
    pixels = np.full(occ.shape, UNKNOWN, np.uint8)
    known = occ >= 0
    pixels[known & (occ > occupied_thresh * 100)] = OCCUPIED
    pixels[known & (occ < free_thresh * 100)] = FREE
    pixels = pixels[::-1]                                     # PGM's first row is the top
    pgm, meta = stem.with_suffix(".pgm"), stem.with_suffix(".yaml")
    h, w = pixels.shape
    pgm.write_bytes(b"P5\n# sojourn slam map\n%d %d\n255\n" % (w, h) + pixels.tobytes())
    meta.write_text(yaml.safe_dump({
        "image": pgm.name, "mode": "trinary", "resolution": float(resolution),
        "origin": [float(origin[0]), float(origin[1]), 0.0], "negate": 0,
        "occupied_thresh": float(occupied_thresh), "free_thresh": float(free_thresh)}, sort_keys=False))
    return pgm, meta


class MapError(ValueError):
    """A map file that cannot be read."""


def read_map(yaml_path: str | Path) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Load a map_server map: (occupancy int8 array with row 0 at the lowest y, as OccupancyGrid:
    100 occupied, 0 free, -1 unknown; resolution; origin x, y). A pixel's occupancy is
    p = (255 − value)/255 (value/255 when negated). Raises MapError naming the file and field."""
    import cv2

    path = Path(yaml_path)
    try:
        meta = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise MapError(f"cannot read map {path}: {e}") from None
    if not isinstance(meta, dict):
        raise MapError(f"{path}: not a map_server YAML (a mapping with image, resolution, origin)")
    missing = [k for k in ("image", "resolution", "origin") if k not in meta]
    if missing:
        raise MapError(f"{path}: missing {', '.join(missing)}")
    image = path.parent / str(meta["image"])
    pixels = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
    if pixels is None:
        raise MapError(f"{path}: cannot read its image {image}")
    try:
        resolution = float(meta["resolution"])
        ox, oy, oyaw = (float(v) for v in meta["origin"])
        occupied, free = float(meta.get("occupied_thresh", 0.65)), float(meta.get("free_thresh", 0.196))
    except (TypeError, ValueError):
        raise MapError(f"{path}: resolution, origin [x, y, yaw] and thresholds must be numbers") from None
    if not resolution > 0:
        raise MapError(f"{path}: resolution must be positive")
    if abs(oyaw) > 1e-6:
        raise MapError(f"{path}: a map origin rotated by {math.degrees(oyaw):.1f}° is not supported")
    p = pixels.astype(float) / 255.0
    p = p if meta.get("negate", 0) else 1.0 - p
    cells = np.where(p > occupied, 100, np.where(p < free, 0, -1)).astype(np.int8)
    return cells[::-1].copy(), resolution, (ox, oy)          # image row 0 is the top (highest y)
