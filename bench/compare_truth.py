#!/usr/bin/env python
"""Do two recordings hold the same drive? Compares their ground-truth poses stamp by stamp.

    .venv/bin/python bench/compare_truth.py run1.mcap run2.mcap [--topic rover/ground_truth]

Prints how many poses each has, how many stamps they share, how many of those differ at all and
the largest position difference. Two lockstep runs of the same launch file should differ in none.
"""

from __future__ import annotations

import argparse
import math
import sys

from sojourn.core.recording import read_messages


def poses(path: str, topic: str) -> dict[int, tuple[float, ...]]:
    out = {}
    for _, _, _, m in read_messages(path, topics=[topic]):
        p, q = m.pose.pose.position, m.pose.pose.orientation
        out[m.header.stamp] = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--topic", default="rover/ground_truth")
    args = ap.parse_args()
    a, b = poses(args.a, args.topic), poses(args.b, args.topic)
    common = sorted(set(a) & set(b))
    if not common:
        print(f"no common stamps on {args.topic} ({len(a)} / {len(b)} poses)")
        return 1
    differ = sum(a[t] != b[t] for t in common)
    largest = max(math.dist(a[t][:3], b[t][:3]) for t in common)
    print(f"poses: {len(a)} / {len(b)}, common {len(common)} up to t={common[-1] / 1e9:.1f} s; differ: {differ}; "
          f"max position difference {largest:.3e} m")
    return 0 if differ == 0 else 2


if __name__ == "__main__":
    sys.exit(main())
