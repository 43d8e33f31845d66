"""A plugin's compute libraries on their own threads or on one: time and CPU per sample, same result.

    .venv/bin/python bench/threads.py [--world plugins/mars_world/worlds/nav_moderate.yaml] [-n 20]

Each sensor's rendering (the stereo pair, a depth frame, a LiDAR scan) is run in a fresh process
twice in the same run: with the libraries' own thread counts (a thread per core) and with the one
thread per library a launched plugin gets (``core/threads.py``), on the same poses along a line
through the world. Printed per sensor: wall and CPU ms per sample (median of ``n``), CPU / wall, and
whether the outputs hash the same. On a machine whose cores other plugins hold, CPU is what a
sample costs the graph.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

from sojourn.core.threads import ONE_THREAD

PROBE = r"""
import sojourn.core
import hashlib, json, sys, time
import numpy as np
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.mars_world.world import load_world
from sojourn.plugins.mars_world.sensor import build_meshes, raycasting_scene
from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer
from sojourn.plugins.depth_camera import DepthCamera, DepthRenderer
from sojourn.plugins.lidar import cast_scan

world, n = sys.argv[1], int(sys.argv[2])
scene = raycasting_scene(build_meshes(load_world(world)))
stereo = StereoRenderer(scene, StereoCamera.Params(world=world))
depth = DepthRenderer(scene, DepthCamera.Params(world=world))
bearings = np.linspace(-np.pi / 2, np.pi / 2, 1000)
sensors = {"stereo pair": lambda pose, k: stereo.render(pose, k * 500_000_000)["left"],
           "depth frame": lambda pose, k: depth.render(pose)[0],
           "lidar scan": lambda pose, k: cast_scan(scene, pose, bearings)}
out = {}
for name, render in sensors.items():
    render(RigidTransform(np.array([0.0, 0.0, 0.3])), 0)          # warm-up (numba, caches)
    walls, cpus, h = [], [], hashlib.md5()
    for k in range(n):
        pose = RigidTransform(np.array([0.5 * k, 0.1 * k, 0.3]))
        w, c = time.perf_counter(), time.process_time()
        h.update(np.ascontiguousarray(render(pose, k)).tobytes())
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    out[name] = {"wall": float(np.median(walls)) * 1e3, "cpu": float(np.median(cpus)) * 1e3, "hash": h.hexdigest()}
print(json.dumps(out))
"""


def run(world: str, n: int, one_thread: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ONE_THREAD}
    if one_thread:
        env.update(ONE_THREAD)
    out = subprocess.run([sys.executable, "-c", PROBE, world, str(n)], env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="plugins/mars_world/worlds/nav_moderate.yaml")
    ap.add_argument("-n", type=int, default=20, help="samples per sensor")
    a = ap.parse_args()
    native, single = run(a.world, a.n, False), run(a.world, a.n, True)
    print(f"{'sensor':<12} {'threads':<18} {'wall ms':>8} {'CPU ms':>8} {'CPU/wall':>8}  same output")
    for name in native:
        for label, r in (("library default", native[name]), ("one (a plugin's)", single[name])):
            same = "yes" if r["hash"] == native[name]["hash"] else "NO"
            print(f"{name:<12} {label:<18} {r['wall']:8.1f} {r['cpu']:8.1f} {r['cpu'] / r['wall']:8.2f}  {same}")
        print(f"{'':<12} CPU saved {1 - single[name]['cpu'] / native[name]['cpu']:.0%}, "
              f"wall ratio (one / default) {single[name]['wall'] / native[name]['wall']:.2f}")


if __name__ == "__main__":
    main()
