"""The mars_world terrain for the simulator: build a world file's meshes once, export them as OBJ
files and a URDF (what DART can load, see :mod:`sojourn.plugins.mars_world.world`) into a cache
folder keyed by a hash of the world's configuration, and place the rover on the relief.

Cache: ``$SOJOURN_CACHE`` or ``$XDG_CACHE_HOME/sojourn`` or ``~/.cache/sojourn``, then
``worlds/<sha256 of the config, 16 hex>/world.urdf``. A folder is complete once its URDF exists
(written last, by a rename), so concurrent simulators never read half a world.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from sojourn.plugins.mars_world.world import DEFAULT_WORLD, WorldConfig, build_meshes, export_urdf, height_at, load_world
from sojourn.plugins.sojourner import RoverGeometry

CACHE_VERSION = "1"   # bump when export_urdf's output changes


def resolve_world(world: str) -> Path:
    """``default`` → the packaged rock field; anything else is a path."""
    return DEFAULT_WORLD if world == "default" else Path(world)


def cache_root() -> Path:
    if os.environ.get("SOJOURN_CACHE"):
        return Path(os.environ["SOJOURN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sojourn"


def world_hash(cfg: WorldConfig) -> str:
    return hashlib.sha256((CACHE_VERSION + cfg.geometry_json()).encode()).hexdigest()[:16]


def terrain_urdf(cfg: WorldConfig, root: Path | None = None) -> Path:
    """The world's URDF in the cache, built and exported on first use."""
    folder = (root or cache_root()) / "worlds" / world_hash(cfg)
    urdf = folder / "world.urdf"
    if urdf.is_file():
        return urdf
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=folder.parent))
    try:
        export_urdf(build_meshes(cfg), tmp)
        tmp.chmod(0o755)   # mkdtemp's 0700 would hide a shared cache from other users
        try:
            tmp.rename(folder)
        except OSError:          # another process got there first
            if not urdf.is_file():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return urdf


def load(world: str) -> tuple[WorldConfig, Path]:
    cfg = load_world(resolve_world(world))
    return cfg, terrain_urdf(cfg)


def resting_z(cfg: WorldConfig, x: float, y: float, yaw: float, geometry: RoverGeometry | None = None,
              clearance: float = 0.002) -> float:
    """base_link's height to drop the rover from at (x, y, yaw): its highest wheel's ground plus the
    wheel radius and ``clearance``, so that no wheel starts inside the relief."""
    g = geometry or RoverGeometry()
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.array([(x + c * px - s * py, y + s * px + c * py) for px, py in g.wheel_positions().values()])
    ground = max(float(np.max(height_at(cfg, pts[:, 0], pts[:, 1]))), float(height_at(cfg, x, y)))
    return ground + g.wheel_radius + clearance
