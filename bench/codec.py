"""Wire codec cost per message: sojourn's codec against plain pydantic JSON of the same message.

    .venv/bin/python bench/codec.py [--seconds 0.5]

Prints, for each payload, encode and decode (decode includes pydantic validation) in µs per
message on one core, in a hot loop, and the ratio of pydantic JSON's round trip to sojourn's.
"""

from __future__ import annotations

import argparse
import time

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

from sojourn.core import codec
from sojourn.schemas import Clock, Header, Image, LaserScan, PointCloud, TFMessage, TransformStamped

SEED = 1


def payloads() -> dict[str, object]:
    rng = np.random.default_rng(SEED)
    h = Header(stamp=1_700_000_000_000_000_000, frame_id="sensor")
    return {
        "clock": Clock(clock=1_234_567_890),
        "tf (4 transforms)": TFMessage(transforms=[TransformStamped(header=h, child_frame_id=f"f{i}") for i in range(4)]),
        "scan 1000 beams": LaserScan(header=h, angle_min=-np.pi, angle_max=np.pi, angle_increment=2 * np.pi / 1000,
                                     range_min=0.1, range_max=30, ranges=rng.uniform(0.1, 30, 1000).astype(np.float32)),
        "cloud 20k points": PointCloud(header=h, points=rng.random((20_000, 3), dtype=np.float32)),
        "image 640x360 f32": Image.from_array(rng.random((360, 640), dtype=np.float32), "32FC1", h),
    }


def per_call_us(fn, seconds: float) -> float:
    n, t0 = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - t0) < seconds:
        for _ in range(10):
            fn()
        n += 10
    return elapsed / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=0.5, help="time per measurement")
    a = ap.parse_args()
    print(f"{'payload':<20}{'bytes':>10}{'encode':>10}{'decode':>10}{'json bytes':>12}{'json enc':>10}"
          f"{'json dec':>10}{'json/sojourn':>14}")
    for name, msg in payloads().items():
        wire, text = codec.encode(msg), msg.model_dump_json()
        cls = type(msg)
        assert codec.decode(wire, cls) == msg
        enc = per_call_us(lambda: codec.encode(msg), a.seconds)
        dec = per_call_us(lambda: codec.decode(wire, cls), a.seconds)
        jenc = per_call_us(lambda: msg.model_dump_json(), a.seconds)
        jdec = per_call_us(lambda: cls.model_validate_json(text), a.seconds)
        print(f"{name:<20}{len(wire):>10}{enc:>8.1f}µs{dec:>8.1f}µs{len(text):>12}{jenc:>8.1f}µs{jdec:>8.1f}µs"
              f"{(jenc + jdec) / (enc + dec):>13.1f}x")


if __name__ == "__main__":
    main()
