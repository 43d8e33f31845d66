"""Sample stereo pair (and depth image) at the default world's start pose, as PNGs:

    python -m sojourn.plugins.stereo_camera.sample docs/images
    # writes stereo_left.png, stereo_right.png, stereo_pair.png (side by side) and depth_camera.png

    python -m sojourn.plugins.stereo_camera.sample --bench
    # prints the median ms per depth frame and per stereo image, at the default and largest sizes
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from sojourn.plugins.depth_camera import sample as depth_sample
from sojourn.plugins.depth_camera.sample import start_pose, write_png
from sojourn.plugins.mars_world import DEFAULT_WORLD, build_meshes, load_world, raycasting_scene


def bench(repeat: int = 10) -> dict[str, float]:
    """Median wall ms per depth frame (640×360, 1280×720) and per stereo image (424×400, 848×800)
    at the default world's start pose."""
    import time

    from sojourn.plugins.depth_camera import DepthCamera, DepthRenderer
    from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer

    cfg = load_world(DEFAULT_WORLD)
    scene, base = raycasting_scene(build_meshes(cfg)), start_pose(cfg)

    def median_ms(f, n: int) -> float:
        f()
        times = []
        for _ in range(n):
            t = time.perf_counter()
            f()
            times.append(time.perf_counter() - t)
        return 1000 * float(np.median(times))

    out = {}
    for w, h in ((640, 360), (1280, 720)):
        depth = DepthRenderer(scene, DepthCamera.Params(width=w, height=h))
        out[f"depth_camera {w}x{h} ms/frame"] = median_ms(lambda: depth.render(base), repeat)
    for w, h in ((424, 400), (848, 800)):
        stereo = StereoRenderer(scene, StereoCamera.Params(width=w, height=h))
        eye = base @ stereo.base_from_optical["left"]
        out[f"stereo_camera {w}x{h} ms/image"] = median_ms(lambda: stereo.render_eye(eye), max(3, repeat // 2))
    return out


def main(argv: list[str] | None = None) -> None:
    from sojourn.plugins.stereo_camera import StereoCamera, StereoRenderer

    args = argv if argv is not None else sys.argv[1:] or ["docs/images"]
    if args[0] == "--bench":
        for name, ms in bench().items():
            print(f"{name}: {ms:.1f}")
        return
    folder = Path(args[0])
    folder.mkdir(parents=True, exist_ok=True)
    cfg = load_world(DEFAULT_WORLD)
    images = StereoRenderer(raycasting_scene(build_meshes(cfg)), StereoCamera.Params()).render(start_pose(cfg))
    for side, image in images.items():
        print(write_png(folder / f"stereo_{side}.png", image))
    gap = np.full((images["left"].shape[0], 8), 255, dtype=np.uint8)
    print(write_png(folder / "stereo_pair.png", np.hstack([images["left"], gap, images["right"]])))
    depth_sample.main([str(folder)])


if __name__ == "__main__":
    main()
