"""Recording encodings, JSON against protobuf: write and read cost per message, and size on disk.

    .venv/bin/python bench/recording.py RECORDING.mcap [-n 30] [--repeat 3]
    .venv/bin/python bench/recording.py RECORDING.mcap --table     # + `sojourn experiment table` on it

RECORDING is one made with every sensor, e.g. the fast figure-eight:

    sojourn launch launch/record_figure8.yaml --arg rtf=0 --arg lockstep=true --arg speed=0.2 \\
        --arg max_turn=0.2 --arg camera_hz=2 --arg depth_hz=1 --arg out=runs/codec/full.mcap

The first ``n`` messages of each kind (LiDAR scan, depth point cloud, camera image, depth image,
TF, odometry) are taken from it; then, for each encoding in the same run, each kind is written
to a file of its own by ``McapRecorder`` (encode + zstd chunks: write, ms per message) and read
back by ``read_messages`` (decompress + rebuild the exact message: read, ms per message), best of
``repeat``; decode is the record → message step alone (what the encoding decides; read adds the
chunk's decompression and CRC); size is the file's bytes per message. With ``--table`` the
recording is converted to the old default (JSON, zstd) and the new (protobuf, lz4) with
``sojourn convert`` (timed), read through whole, and ``sojourn experiment table`` is timed on
both; the two tables' rows must agree to the digit.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sojourn.core import codec
from sojourn.core.recording import McapRecorder, read_messages, record_codec

ROOT = Path(__file__).resolve().parents[1]
KINDS = {"scan": "scan", "point cloud": "points", "camera image": "left/image_raw", "depth image": "depth",
         "tf": "tf", "odometry": "odom"}


def samples(path: Path, n: int, namespace: str) -> dict[str, list]:
    keys = {f"{namespace}/{topic}": kind for kind, topic in KINDS.items()}
    out: dict[str, list] = {kind: [] for kind in KINDS}
    for key, _, log_time, msg in read_messages(path, list(keys)):
        if len(out[keys[key]]) < n:
            out[keys[key]].append((log_time, msg))
        if all(len(v) >= n for v in out.values()):
            break
    return out


# (encoding, chunk compression): the old default, the new encoding alone and uncompressed, the new default.
SETUPS = [("json", "zstd"), ("protobuf", "zstd"), ("protobuf", "none"), ("protobuf", "lz4")]


def measure(messages: list, encoding: str, compression: str, work: Path, repeat: int) -> dict[str, float]:
    """Per message: write, decode and read ms, bytes on disk."""
    codec_ = record_codec(messages[0][1].__type_name__, encoding)
    path, write, decode, read = work / f"kind.{encoding}.{compression}.mcap", [], [], []
    records = [codec_.to_record(m)[2] for _, m in messages]
    type_name = messages[0][1].__type_name__
    for _ in range(repeat):
        t = time.perf_counter()
        with McapRecorder(path, encoding=encoding, compression=compression, flush_period_s=3600) as rec:
            for log_time, msg in messages:
                rec.write("bench/kind", msg, log_time)
        write.append(time.perf_counter() - t)
        t = time.perf_counter()
        for r in records:
            codec_.from_record(type_name, r)
        decode.append(time.perf_counter() - t)
        t = time.perf_counter()
        back = [m for *_, m in read_messages(path)]
        read.append(time.perf_counter() - t)
        assert len(back) == len(messages) and all(a == b for (_, a), b in zip(messages, back)), "not exact"
    n = len(messages)
    return {"write": 1e3 * min(write) / n, "decode": 1e3 * min(decode) / n, "read": 1e3 * min(read) / n,
            "bytes": path.stat().st_size / n}


def table_run(path: Path, work: Path) -> None:
    sojourn = str(ROOT / ".venv" / "bin" / "sojourn")
    tables = {}
    print("\n| recording | encoding, chunks | convert [s] | size [MiB] | messages | read all [s] | experiment table [s] |"
          "\n|---|---|---:|---:|---:|---:|---:|")
    setups = [SETUPS[0], SETUPS[-1]]
    for encoding, compression in setups:
        target = work / f"full.{encoding}.{compression}.mcap"
        t = time.perf_counter()
        subprocess.run([sojourn, "convert", str(path), "-o", str(target), "--encoding", encoding,
                        "--compression", compression], check=True, stdout=subprocess.DEVNULL)
        convert_s = time.perf_counter() - t
        t = time.perf_counter()
        count = sum(1 for _ in read_messages(target))
        read_s = time.perf_counter() - t
        out = work / f"table.{encoding}.{compression}"
        t = time.perf_counter()
        subprocess.run([sojourn, "experiment", "table", str(target), "-o", str(out)], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        table_s = time.perf_counter() - t
        # The table's rows (its notes name the file and time the stages).
        tables[encoding] = [line for line in (out / "table.md").read_text().splitlines() if line.startswith("| ")]
        print(f"| {path.name} | {encoding}, {compression} | {convert_s:.1f} | {target.stat().st_size / 2**20:.1f} | "
              f"{count} | {read_s:.1f} | {table_s:.1f} |", flush=True)
        target.unlink()
    same = len({tuple(v) for v in tables.values()}) == 1
    print(f"\nthe tables {'agree' if same else 'DIFFER'} ({', '.join(tables)})")
    if not same:
        sys.exit(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording", type=Path)
    ap.add_argument("-n", type=int, default=30, help="messages of each kind")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--namespace", default="rover")
    ap.add_argument("--table", action="store_true", help="also time `sojourn experiment table` on each encoding")
    ap.add_argument("--only-table", action="store_true", help="just the --table part")
    ap.add_argument("--work", type=Path, help="scratch directory (default: a temporary one)")
    a = ap.parse_args()
    work = a.work or Path(tempfile.mkdtemp(prefix="bench_recording_"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        if a.only_table:
            table_run(a.recording, work)
            return
        kinds = samples(a.recording, a.n, a.namespace)
        print(f"{a.recording}: {a.n} messages of each kind, best of {a.repeat}\n")
        print("| message | on the bus [kB] | encoding | chunks | write [ms] | decode [ms] | read [ms] | on disk [kB] "
              "| decode vs json | read vs json |")
        print("|---|---:|---|---|---:|---:|---:|---:|---:|---:|")
        for kind, messages in kinds.items():
            if not messages:
                print(f"| {kind} | (none in the recording) |")
                continue
            raw = len(codec.encode(messages[0][1])) / 1e3   # its bus payload, for scale
            base = None
            for encoding, compression in SETUPS:
                f = measure(messages, encoding, compression, work, a.repeat)
                base = base or f
                print(f"| {kind} | {raw:.1f} | {encoding} | {compression} | {f['write']:.3f} | {f['decode']:.3f} | "
                      f"{f['read']:.3f} | {f['bytes'] / 1e3:.1f} | {base['decode'] / f['decode']:.1f}× | "
                      f"{base['read'] / f['read']:.1f}× |", flush=True)
        if a.table:
            table_run(a.recording, work)
    finally:
        if a.work is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
