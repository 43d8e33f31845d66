"""Maps and trajectories on disk: ROS map_server's PGM + YAML, and TUM trajectory files.

map_server format (http://wiki.ros.org/map_server): an 8-bit PGM whose first row is the map's
top (highest y), and a YAML with image, resolution, origin [x, y, yaw] of the lower-left pixel,
negate, occupied_thresh and free_thresh. Written in "trinary" mode: 0 (black) occupied, 254
free, 205 unknown, as map_saver does. TUM (Sturm et al. 2012): one pose per line,
``t x y z qx qy qz qw``, t in seconds.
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


def read_map(yaml_path: str | Path) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Load a map_server map: (occupancy int8 array with row 0 at the lowest y, as OccupancyGrid:
    100 occupied, 0 free, -1 unknown; resolution; origin x, y). Raises ValueError on a bad file."""
    meta_path = Path(yaml_path)
    meta = yaml.safe_load(meta_path.read_text())
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise ValueError(f"{meta_path}: map YAML has no {key!r}")
    pixels = read_pgm(meta_path.parent / meta["image"])
    p = (255 - pixels.astype(np.float64)) / 255.0 if not meta.get("negate", 0) else pixels / 255.0
    occ = np.full(pixels.shape, -1, np.int8)
    occ[p > float(meta.get("occupied_thresh", 0.65))] = 100
    occ[p < float(meta.get("free_thresh", 0.196))] = 0
    return occ[::-1].copy(), float(meta["resolution"]), (float(meta["origin"][0]), float(meta["origin"][1]))


def read_pgm(path: str | Path) -> np.ndarray:
    """An 8-bit binary (P5) PGM as a uint8 array, first row first."""
    data = Path(path).read_bytes()
    tokens, pos = [], 0
    while len(tokens) < 4:
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        tokens.append(data[pos:end])
        pos = end
    if tokens[0] != b"P5" or int(tokens[3]) > 255:
        raise ValueError(f"{path}: not an 8-bit binary PGM (P5)")
    w, h = int(tokens[1]), int(tokens[2])
    pixels = np.frombuffer(data, np.uint8, w * h, pos + 1)
    return pixels.reshape(h, w)


def write_tum(path: str | Path, stamps_ns: np.ndarray, poses: np.ndarray) -> Path:
    """Planar poses (N×3: x, y, θ) at ``stamps_ns`` as a TUM file (z = 0, yaw quaternion)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as f:
        f.write("# timestamp x y z qx qy qz qw\n")
        for t, (x, y, th) in zip(stamps_ns, poses):
            f.write(f"{int(t) // 1_000_000_000}.{int(t) % 1_000_000_000:09d} {x:.6f} {y:.6f} 0 "
                    f"0 0 {math.sin(th / 2):.9f} {math.cos(th / 2):.9f}\n")
    return path
