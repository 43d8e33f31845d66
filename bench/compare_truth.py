#!/usr/bin/env python
"""Do two recordings hold the same drive? Compares them topic by topic, message by message.

    .venv/bin/python bench/compare_truth.py run1.mcap run2.mcap                  # every common topic
    .venv/bin/python bench/compare_truth.py run1.mcap run2.mcap --topic rover/ground_truth

Messages are paired by their header stamp (by log time where they have none) and compared
exactly, on their bytes on the bus. Per topic: how many each run has, how many stamps both have,
how many of those differ, the stamp of the first that differs and, for messages small enough to
keep (up to 10 000 numbers), the largest difference of any number in them. Topics are listed by
their first difference, so the stage where two runs part comes first: a ground truth that differs
means the physics or its inputs did; a visual odometry that differs on identical images means
the odometry did. Two lockstep runs of the same launch file should differ nowhere.
Exit status: 0 all identical, 2 some differ, 1 nothing to compare.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from dataclasses import dataclass, field

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np

from sojourn.core import codec
from sojourn.core.recording import read_messages

KEEP = 10_000   # numbers per message kept for the largest difference


@dataclass
class Topic:
    messages: dict[int, tuple[bytes, np.ndarray | None]] = field(default_factory=dict)
    count: int = 0


def numbers(value) -> list[np.ndarray]:
    """Every number in a message's dump, as float64 arrays."""
    if isinstance(value, np.ndarray):
        return [value.astype(np.float64).ravel()] if value.dtype.kind in "fiub" else []
    if isinstance(value, dict):
        return [a for v in value.values() for a in numbers(v)]
    if isinstance(value, (list, tuple)):
        return [a for v in value for a in numbers(v)]
    if isinstance(value, (bool, int, float)):
        return [np.array([float(value)])]
    return []


def big(msg) -> bool:
    """An image or a cloud: compared by its bytes only (its numbers are not kept)."""
    return any(isinstance(v, np.ndarray) and v.size > KEEP for v in vars(msg).values())


def load(path: str, topics: list[str] | None) -> dict[str, Topic]:
    out: dict[str, Topic] = {}
    for key, _, log_time, msg in read_messages(path, topics=topics):
        stamp = getattr(getattr(msg, "header", None), "stamp", 0) or log_time
        digest = hashlib.blake2b(codec.encode(msg), digest_size=16).digest()
        values = [] if big(msg) else numbers(msg.model_dump())
        flat = np.concatenate(values) if values and sum(len(v) for v in values) <= KEEP else None
        t = out.setdefault(key, Topic())
        t.messages[stamp] = (digest, flat)
        t.count += 1
    return out


def compare(a: Topic, b: Topic) -> dict:
    common = sorted(set(a.messages) & set(b.messages))
    differ = [s for s in common if a.messages[s][0] != b.messages[s][0]]
    largest = None
    for s in differ:
        x, y = a.messages[s][1], b.messages[s][1]
        if x is not None and y is not None and len(x) == len(y):
            with np.errstate(invalid="ignore"):
                d = np.abs(x - y)
            d = d[~(np.isnan(x) & np.isnan(y))]
            largest = max(largest or 0.0, float(np.nanmax(d)) if d.size else 0.0)
    return {"count": (a.count, b.count), "common": len(common), "differ": len(differ),
            "first": differ[0] if differ else None, "largest": largest}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--topic", action="append", help="compare only this key (repeatable; default every key)")
    args = ap.parse_args()
    a, b = load(args.a, args.topic), load(args.b, args.topic)
    keys = sorted(set(a) & set(b))
    only = sorted(set(a) ^ set(b))
    if not keys:
        print(f"no topic in common ({len(a)} / {len(b)} topics)")
        return 1
    rows = {k: compare(a[k], b[k]) for k in keys}
    order = sorted(keys, key=lambda k: (rows[k]["first"] is None, rows[k]["first"] or 0, k))
    print(f"{args.a} against {args.b}\n")
    print("| topic | messages | common stamps | differ | first difference at [s] | largest difference |")
    print("|---|---:|---:|---:|---:|---:|")
    for k in order:
        r = rows[k]
        first = "–" if r["first"] is None else f"{r['first'] / 1e9:.3f}"
        largest = "–" if r["largest"] is None else f"{r['largest']:.3e}"
        print(f"| {k} | {r['count'][0]} / {r['count'][1]} | {r['common']} | {r['differ']} | {first} | {largest} |")
    if only:
        print(f"\nin one recording only: {', '.join(only)}")
    return 2 if any(r["differ"] for r in rows.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
