"""Soak: the rover graph driving the figure-eight over and over, as fast as the physics can
(launch/record_figure8.yaml, rtf=0, every sensor, the recorder on), for a long time, with the
resident memory (RSS) of every process sampled; prints each process's growth from minute
``--from-min`` to the end. Goal (issue 7): under 10 % for every process over an hour.

    .venv/bin/python bench/soak.py                       # one hour
    .venv/bin/python bench/soak.py --minutes 20 --csv runs/soak/rss.csv
    .venv/bin/python bench/soak.py --minutes 2 --from-min 0.5   # smoke run

The recording goes to ``--out`` (default a temporary file, deleted at the end): it grows on disk,
not in memory. The sim time reached is read from the `rover/clock` key.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def process_name(p: psutil.Process) -> str:
    cmd = p.cmdline()
    if "--name" in cmd:
        return cmd[cmd.index("--name") + 1]
    return "launcher" if "launch" in cmd else p.name()


def sample(root: psutil.Process) -> dict[str, int]:
    rss = {}
    for p in [root, *root.children(recursive=True)]:
        try:
            rss[process_name(p)] = p.memory_info().rss
        except psutil.Error:
            pass  # it just exited (a respawn, say)
    return rss


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=60.0, help="length of the run (wall time)")
    ap.add_argument("--from-min", type=float, default=5.0, help="growth is measured from this minute to the end")
    ap.add_argument("--every-s", type=float, default=10.0, help="sampling period")
    ap.add_argument("--camera-hz", type=float, default=1.0, help="depth and stereo camera rate (sim time)")
    ap.add_argument("--laps", type=int, default=20, help="figure-eights to drive (~290 s of sim time each); "
                    "the run ends early if they are done (the follower is required)")
    ap.add_argument("--port", type=int, default=7467, help="the run's bus port (loopback)")
    ap.add_argument("--out", help="recording path (default: a temporary file, deleted)")
    ap.add_argument("--csv", help="write every sample here: minute, process, rss_bytes")
    a = ap.parse_args()

    tmp = None
    if a.out is None:
        tmp = tempfile.TemporaryDirectory(prefix="sojourn-soak-")
        a.out = str(Path(tmp.name) / "soak.mcap")
    namespace = f"soak{os.getpid()}"
    launch_file = Path(tempfile.mkstemp(suffix=".yaml", prefix="soak-")[1])
    # The figure-eight launch, in its own namespace and port, with laps enough for the whole run.
    text = (ROOT / "launch" / "record_figure8.yaml").read_text()
    text = text.replace("namespace: rover", f"namespace: {namespace}\nbus: {{listen: [tcp/127.0.0.1:{a.port}]}}", 1)
    launch_file.write_text(text)
    cmd = [sys.executable, "-m", "sojourn.core.cli", "launch", str(launch_file), "--for", str(a.minutes * 60),
           "--arg", "rtf=0", "--arg", "speed=0.2", "--arg", "max_turn=0.2", "--arg", f"laps={a.laps}",
           "--arg", f"camera_hz={a.camera_hz}", "--arg", f"out={a.out}"]
    log_path = Path(tempfile.gettempdir()) / f"soak-{os.getpid()}.log"
    log = open(log_path, "w")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    root = psutil.Process(proc.pid)

    from sojourn.core import bus, codec
    from sojourn.schemas import Clock
    sim_ns = [0]
    session = None

    def on_clock(s) -> None:
        sim_ns[0] = codec.decode(s.payload.to_bytes(), Clock).clock

    samples: list[tuple[float, dict[str, int]]] = []
    t0 = time.monotonic()
    print(f"soak: {a.minutes:g} min of the figure-eight at rtf=0 (log: {log_path})", flush=True)
    try:
        while proc.poll() is None:
            if session is None:
                try:
                    session = bus.open_client(f"tcp/127.0.0.1:{a.port}")
                    session.declare_subscriber(f"{namespace}/clock", on_clock)
                except bus.BusError:
                    session = None
            minute = (time.monotonic() - t0) / 60
            samples.append((minute, sample(root)))
            if len(samples) % max(1, int(300 / a.every_s)) == 0:
                total = sum(samples[-1][1].values())
                print(f"  {minute:5.1f} min: {len(samples[-1][1])} processes, {total / 2**20:7.1f} MiB, "
                      f"sim time {sim_ns[0] / 1e9:7.1f} s", flush=True)
            threading.Event().wait(a.every_s)
    except KeyboardInterrupt:
        proc.send_signal(2)
    proc.wait()
    if session is not None:
        session.close()
    log.close()

    if a.csv:
        Path(a.csv).parent.mkdir(parents=True, exist_ok=True)
        with open(a.csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["minute", "process", "rss_bytes"])
            for minute, rss in samples:
                for name, v in rss.items():
                    w.writerow([f"{minute:.3f}", name, v])

    wall = samples[-1][0] * 60 if samples else 0.0
    base = next((rss for minute, rss in samples if minute >= a.from_min), None)
    if base is None or len(samples) < 2:
        print(f"the run ended after {wall:.0f} s, before minute {a.from_min:g}: no figure (see {log_path})")
        return 1
    end = samples[-1][1]
    print(f"\nsim time {sim_ns[0] / 1e9:.0f} s in {wall:.0f} s of wall time ({sim_ns[0] / 1e9 / max(wall, 1e-9):.2f}x real "
          f"time); launcher exit {proc.returncode}; RSS from minute {a.from_min:g} to {samples[-1][0]:.1f}:")
    rows = [("process", f"MiB @ {a.from_min:g} min", "MiB @ end", "max MiB after", "growth")]
    for name in sorted(base, key=lambda n: -base[n]):
        if name not in end:
            rows.append((name, f"{base[name] / 2**20:.1f}", "(gone)", "", ""))
            continue
        peak = max(rss.get(name, 0) for minute, rss in samples if minute >= a.from_min)
        rows.append((name, f"{base[name] / 2**20:.1f}", f"{end[name] / 2**20:.1f}", f"{peak / 2**20:.1f}",
                     f"{(end[name] - base[name]) / base[name] * 100:+.1f} %"))
    tb, te = sum(base.values()), sum(end.values())
    rows.append(("all", f"{tb / 2**20:.1f}", f"{te / 2**20:.1f}", "", f"{(te - tb) / tb * 100:+.1f} %"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths)))
    if tmp is not None:
        tmp.cleanup()
    launch_file.unlink()
    return 0


if __name__ == "__main__":
    sys.exit(main())
