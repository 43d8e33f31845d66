"""Sample depth image at the default world's start pose, as a colour-mapped PNG (no dependency
beyond numpy and zlib):

    python -m sojourn.plugins.depth_camera.sample docs/images      # writes depth_camera.png
"""

from __future__ import annotations

import struct
import sys
import zlib
from pathlib import Path

import numpy as np

from sojourn.core.transforms import RigidTransform
from sojourn.plugins.mars_world import DEFAULT_WORLD, build_meshes, height_at, load_world, raycasting_scene

#: Wheel radius: base_link's height above the ground at the start, as in the lidar's tests.
START_HEIGHT_M = 0.065


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an H×W (grey) or H×W×3 (RGB) uint8 array as an 8-bit PNG."""
    image = np.ascontiguousarray(image, dtype=np.uint8)
    h, w = image.shape[:2]
    colour = 2 if image.ndim == 3 else 0
    raw = b"".join(b"\x00" + image[row].tobytes() for row in range(h))  # filter 0 per row

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    path = Path(path)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, colour, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))
    return path


# A turbo-like ramp: near is red, far is blue; no return is black.
_RAMP = np.array([[122, 4, 3], [240, 80, 20], [250, 190, 40], [160, 240, 60], [40, 200, 160],
                  [40, 120, 230], [48, 18, 59]], dtype=np.float64)


def colorize_depth(depth: np.ndarray, near: float, far: float) -> np.ndarray:
    """H×W×3 uint8 of a depth image (m; black where not finite: no return within range)."""
    ok = np.isfinite(depth)
    # On a square-root scale, so that the near ground, where most pixels are, shows its gradient.
    t = np.sqrt(np.clip((np.where(ok, depth, far) - near) / (far - near), 0.0, 1.0)) * (len(_RAMP) - 1)
    i = np.minimum(t.astype(int), len(_RAMP) - 2)
    f = (t - i)[..., None]
    rgb = _RAMP[i] * (1 - f) + _RAMP[i + 1] * f
    rgb[~ok] = 0
    return rgb.astype(np.uint8)


def start_pose(cfg) -> RigidTransform:
    """base_link at the world origin on the ground, facing east (world x)."""
    return RigidTransform.from_xyz_yaw(0.0, 0.0, float(height_at(cfg, 0.0, 0.0)) + START_HEIGHT_M, 0.0)


def main(argv: list[str] | None = None) -> None:
    from sojourn.plugins.depth_camera import DepthCamera, DepthRenderer

    folder = Path((argv if argv is not None else sys.argv[1:] or ["docs/images"])[0])
    folder.mkdir(parents=True, exist_ok=True)
    cfg = load_world(DEFAULT_WORLD)
    params = DepthCamera.Params()
    depth, points = DepthRenderer(raycasting_scene(build_meshes(cfg)), params).render(start_pose(cfg))
    out = write_png(folder / "depth_camera.png", colorize_depth(depth, params.range_min, params.range_max))
    print(f"{out}: {depth.shape[1]}×{depth.shape[0]}, {len(points)} points, "
          f"{depth[np.isfinite(depth)].min():.2f}–{depth[np.isfinite(depth)].max():.2f} m")


if __name__ == "__main__":
    main()
