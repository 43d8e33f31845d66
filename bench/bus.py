#!/usr/bin/env python
"""Bus benchmark: round-trip latency and throughput of sojourn against raw Zenoh.

    .venv/bin/python bench/bus.py            # full run (about 75 s on 2 cores)
    .venv/bin/python bench/bus.py --quick    # smoke run
    .venv/bin/python bench/bus.py --repeat 3 # median of 3 runs

Three payloads, with seeded data: a small ``Clock`` message (64 bytes encoded), a 1000-beam
float32 ``LaserScan`` and a 640×360 float32 ``Image`` ("32FC1").

Both paths use the same topology: a router opened in this (the bench) process with
``open_router``, and every measuring process a separate OS process that joins as a peer with
``open_peer``, so data flows over direct peer-to-peer TCP links on loopback. Both use Zenoh's
default publisher (congestion control DROP, priority Data, not express), because that is what
sojourn's ``_Output`` declares, and plain Python callables as subscriber callbacks (Zenoh's
default indirect callback thread), as ``_Subscription`` does.

* latency: a ping process sends one message and waits for the echo before sending the next.
  sojourn: the echo is a real Plugin run by NodeRuntime (payload copied out of Zenoh, queued
  to the node's main thread, decoded and validated, handed to ``on_ping_*``, which publishes it
  back with ``self.publish``, i.e. encodes it again); the ping side encodes each ping with
  ``codec.encode`` and decodes and validates each reply with ``codec.decode(payload, Type)``.
  raw: the echo is a plain Zenoh subscriber that republishes ``sample.payload``; the ping side
  puts the same, already encoded bytes and only waits for the reply sample.
* where the round trip goes (latency only): ``parse`` and ``typed`` echo and ping like raw-read
  (plain Zenoh callbacks that copy each payload out) and also parse the fields JSON and map the
  arrays without validating (parse), or decode and encode with sojourn's codec (typed), so
  raw → raw-read → parse → typed → sojourn each add one piece of work.
* throughput: a sender process publishes as fast as it can; the receiver counts messages over a
  fixed window after a warm-up that starts at the first message it receives. sojourn: the
  sender is a Plugin calling ``self.publish`` in a loop (so it encodes every message), the
  receiver a Plugin counting handler calls, with an input queue deep enough not to drop at its
  own level. raw: the sender puts the same encoded bytes, the receiver counts samples.

Children are this script run with ``--role ...``; each prints ``READY`` and ``RESULT {json}``
lines on stdout and exits when its stdin closes, so none outlives the bench.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import queue
import signal
import statistics
import subprocess
import sys
import threading
import time
import uuid
from typing import Any

import sojourn.core  # noqa: E402,F401  (numpy's and OpenCV's SIMD kernels pinned before they load: core/simd.py)
import numpy as np
from pydantic_core import from_json

from sojourn.core import bus, codec
from sojourn.core.message import Message
from sojourn.core.node import NodeRuntime, tune_allocator
from sojourn.core.plugin import Input, Output, Plugin
from sojourn.schemas import Clock, Header, Image, LaserScan

SEED = 20240611
PAYLOADS = ("small", "scan", "image")
# raw: plain Zenoh that forwards payloads it never reads (the strict baseline the goals use);
# raw-read: plain Zenoh that copies each received payload into Python bytes, as a program that
# uses the data must; sojourn: typed messages through plugins.
PATHS = ("raw", "raw-read", "sojourn")
# Latency only, to show where sojourn's round trip goes (each adds one thing to the one before):
# parse: each side parses the fields JSON and maps the arrays of what it receives (no message
# object, no validation, the echo returns the bytes it got), the least Python work that gives a
# program typed fields; typed: sojourn's codec on both sides (decode with validation, encode) run
# in Zenoh's callback, without the plugin runtime (queue, node thread, dispatch).
DIAG_PATHS = ("parse", "typed")
TYPES: dict[str, type[Message]] = {"small": Clock, "scan": LaserScan, "image": Image}
SINK_QUEUE_BYTES = 512 * 1024 * 1024  # the throughput sink's input queue may hold this much


def make_message(name: str) -> Message:
    rng = np.random.default_rng(SEED)
    if name == "small":
        # 1.23 s of sim time: 64 bytes encoded (a wall-clock stamp, 19 digits, would be 72).
        return Clock(clock=1_234_567_890)
    if name == "scan":
        n = 1000
        ranges = rng.uniform(0.1, 30.0, n).astype(np.float32)
        ranges[rng.random(n) < 0.05] = np.inf
        return LaserScan(header=Header(stamp=1_700_000_000_000_000_000, frame_id="laser"),
                         angle_min=-np.pi, angle_max=np.pi, angle_increment=2 * np.pi / n,
                         scan_time=0.1, range_min=0.1, range_max=30.0, ranges=ranges)
    if name == "image":
        depth = rng.uniform(0.3, 10.0, (360, 640)).astype(np.float32)
        return Image.from_array(depth, "32FC1", Header(stamp=1_700_000_000_000_000_000, frame_id="camera"))
    raise ValueError(name)


# ==== child processes ==========================================================================

STOP = threading.Event()


def _emit(kind: str, data: Any = None) -> None:
    sys.stdout.write(kind if data is None else f"{kind} {json.dumps(data)}")
    sys.stdout.write("\n")
    sys.stdout.flush()


def _watch_stdin() -> None:
    """The parent holds our stdin: EOF means stop (or that the parent died). Exit hard soon after,
    whatever the main thread is doing, so no child outlives the bench."""
    def watch() -> None:
        # os.read, not sys.stdin: a daemon thread blocked inside the buffered reader makes
        # interpreter shutdown abort ("could not acquire lock for <stdin>").
        try:
            while os.read(0, 4096):
                pass
        except OSError:
            pass
        STOP.set()
        time.sleep(5.0)
        os._exit(0)
    threading.Thread(target=watch, daemon=True, name="stdin-watch").start()


def _run_node(plugin_cls: type[Plugin], name: str, ns: str, endpoint: str) -> int:
    rt = NodeRuntime(plugin_cls, name, plugin_cls.Params(), namespace=ns, endpoint=endpoint)
    plugin_cls.runtime = rt  # lets the sender/sink stop the node from inside
    status: list[int] = []
    thread = threading.Thread(target=lambda: status.append(rt.run(install_signals=False)), daemon=True)
    thread.start()
    while thread.is_alive() and not STOP.wait(0.1):
        pass
    rt.request_stop()
    thread.join(5.0)
    return status[0] if status else 1


# -- latency ----------------------------------------------------------------------------------

def _echo_handler(p: str):
    def handler(self, msg):
        self.publish(f"pong_{p}", msg)
    return handler


class BenchEcho(Plugin):
    """Echoes each ping_<payload> back on pong_<payload>."""

    inputs = {f"ping_{p}": Input(TYPES[p]) for p in PAYLOADS}
    outputs = {f"pong_{p}": Output(TYPES[p]) for p in PAYLOADS}
    on_ping_small = _echo_handler("small")
    on_ping_scan = _echo_handler("scan")
    on_ping_image = _echo_handler("image")

    def on_start(self) -> None:
        _emit("READY")


def parse_only(payload: bytes) -> tuple[Any, list[np.ndarray]]:
    """The fields (parsed JSON) and arrays of a sojourn payload, neither validated nor made a message."""
    _name, fields, arrays = codec.split(payload)
    return from_json(fields), arrays


def _echo_callback(path: str, pub, T: type[Message]):
    """What the echo does with each ping on ``path`` before sending it back."""
    if path == "typed":
        return lambda s: pub.put(codec.encode(codec.decode(s.payload.to_bytes(), T)))
    if path == "parse":
        def parse(s) -> None:
            payload = s.payload.to_bytes()
            parse_only(payload)
            pub.put(payload)
        return parse
    if path == "raw-read":  # a raw Zenoh program that uses what it receives copies it out first
        return lambda s: pub.put(s.payload.to_bytes())
    return lambda s: pub.put(s.payload)


def role_echo(a: argparse.Namespace) -> int:
    if a.path == "sojourn":
        return _run_node(BenchEcho, "echo", a.ns, a.endpoint)
    if a.path in DIAG_PATHS:
        tune_allocator()  # these stand for sojourn processes, which all tune it
    session = bus.open_peer(a.endpoint)
    keep = []
    for p in PAYLOADS:
        pub = session.declare_publisher(f"{a.ns}/pong_{p}")
        keep.append((pub, session.declare_subscriber(f"{a.ns}/ping_{p}", _echo_callback(a.path, pub, TYPES[p]))))
    _emit("READY")
    STOP.wait()
    session.close()
    return 0


def role_ping(a: argparse.Namespace) -> int:
    sojourn = a.path in ("sojourn", "typed")  # these encode each ping and decode each reply
    if sojourn or a.path == "parse":
        tune_allocator()  # the ping stands for a sojourn node
    session = bus.open_peer(a.endpoint)
    try:
        for p in a.payloads.split(","):
            msg, T = make_message(p), TYPES[p]
            payload = codec.encode(msg)
            n, warm = (a.n_image, a.warm_image) if p == "image" else (a.n, a.warm)
            replies: queue.SimpleQueue = queue.SimpleQueue()
            pub = session.declare_publisher(f"{a.ns}/ping_{p}")
            if a.path != "raw":  # copy the payload out, as a node's input does
                sub = session.declare_subscriber(f"{a.ns}/pong_{p}", lambda s: replies.put(s.payload.to_bytes()))
            else:
                sub = session.declare_subscriber(f"{a.ns}/pong_{p}", lambda s: replies.put(s.payload))

            def once(timeout: float) -> int | None:
                t0 = time.perf_counter_ns()
                pub.put(codec.encode(msg) if sojourn else payload)
                try:
                    reply = replies.get(timeout=timeout)
                except queue.Empty:
                    return None
                if sojourn:
                    codec.decode(reply, T)
                elif a.path == "parse":
                    parse_only(reply)
                return time.perf_counter_ns() - t0

            # Until the echo's subscriber is known here, pings go nowhere: retry, then drain.
            deadline = time.monotonic() + 15.0
            while once(0.2) is None:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"no echo for {p} within 15 s")
            time.sleep(0.2)
            while not replies.empty():
                replies.get()
            pub.put(payload)  # a correctness check, outside the timing
            got = replies.get(timeout=5.0)
            if (codec.decode(got, T) != msg) if sojourn else (bytes(got if isinstance(got, bytes) else got.to_bytes()) != payload):
                raise RuntimeError(f"echo of {p} came back changed")
            lost = 0
            for _ in range(warm):
                lost += once(2.0) is None
            samples = []
            while len(samples) < n:
                rtt = once(2.0)
                if rtt is None:
                    lost += 1
                    if lost > 5:
                        raise RuntimeError(f"{lost} pings of {p} got no reply")
                    while not replies.empty():
                        replies.get()
                    continue
                samples.append(rtt)
            sub.undeclare()
            pub.undeclare()
            _emit("RESULT", {"payload": p, "bytes": len(payload), "rtt_ns": samples, "lost": lost})
    finally:
        session.close()
    return 0


# -- throughput -------------------------------------------------------------------------------

def _sink_depth(p: str) -> int:
    return max(64, min(1_000_000, SINK_QUEUE_BYTES // len(codec.encode(make_message(p)))))


class _Window:
    """Counts events in [first + warm, first + warm + window)."""

    def __init__(self, warm: float, window: float):
        self.warm, self.window = warm, window
        self.first = self.start = self.end = None
        self.count = 0

    def hit(self) -> None:
        now = time.perf_counter()
        if self.first is None:
            self.first, self.start, self.end = now, now + self.warm, now + self.warm + self.window
        elif self.start <= now < self.end:
            self.count += 1

    def done(self) -> bool:
        return self.end is not None and time.perf_counter() >= self.end

    def rate(self) -> float:
        return self.count / self.window


def _sink_plugin(p: str, win: _Window):
    class BenchSink(Plugin):
        """Counts handler calls on its one input."""

        inputs = {"data": Input(TYPES[p], queue=_sink_depth(p))}

        def on_data(self, msg: Message) -> None:
            win.hit()

        def on_start(self) -> None:
            self.every(0.05, self.check)
            _emit("READY")

        def check(self) -> None:
            if win.done():
                info = self.runtime.info()["inputs"]["data"]
                _emit("RESULT", {"payload": p, "count": win.count, "rate": win.rate(),
                                 "received": info["received"], "dropped": info["dropped"],
                                 "invalid": info["invalid"]})
                self.runtime.request_stop()

    return BenchSink


def role_sink(a: argparse.Namespace) -> int:
    win = _Window(a.warmup, a.window)
    if a.path == "sojourn":
        return _run_node(_sink_plugin(a.payload, win), "sink", a.ns, a.endpoint)
    session = bus.open_peer(a.endpoint)
    received = [0]
    read = a.path == "raw-read"

    def on_sample(sample) -> None:
        if read:
            sample.payload.to_bytes()
        received[0] += 1
        win.hit()
    sub = session.declare_subscriber(f"{a.ns}/data", on_sample)
    _emit("READY")
    while not win.done() and not STOP.wait(0.05):
        pass
    if win.done():
        _emit("RESULT", {"payload": a.payload, "count": win.count, "rate": win.rate(),
                         "received": received[0], "dropped": 0, "invalid": 0})
    sub.undeclare()
    session.close()
    return 0


class BenchSender(Plugin):
    """Publishes one message as fast as it can until told to stop."""

    outputs = {"data": Output(Message)}  # replaced per payload in role_sender
    message: Message

    def on_start(self) -> None:
        _emit("READY")
        threading.Thread(target=self._loop, daemon=True).start()

    def _loop(self) -> None:
        # Off the main thread so the node keeps spinning; nothing else runs on it here.
        msg, publish, sent = self.message, self.publish, 0
        while not STOP.is_set():
            publish("data", msg)
            sent += 1
        _emit("SENT", {"sent": sent})


def role_sender(a: argparse.Namespace) -> int:
    msg = make_message(a.payload)
    if a.path == "sojourn":
        cls = type("BenchSender", (BenchSender,), {"outputs": {"data": Output(TYPES[a.payload])}, "message": msg})
        return _run_node(cls, "sender", a.ns, a.endpoint)
    session = bus.open_peer(a.endpoint)
    pub = session.declare_publisher(f"{a.ns}/data")
    payload, sent = codec.encode(msg), 0
    _emit("READY")
    while not STOP.is_set():
        pub.put(payload)
        sent += 1
    _emit("SENT", {"sent": sent})
    session.close()
    return 0


ROLES = {"echo": role_echo, "ping": role_ping, "sink": role_sink, "sender": role_sender}


# ==== the bench (parent) =======================================================================

class Child:
    """One child process, its stdout lines in a queue and the tail of its stderr kept."""

    def __init__(self, args: list[str]):
        self.args = args
        self.proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), *args],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     start_new_session=True)
        self.lines: queue.SimpleQueue = queue.SimpleQueue()
        self.err: collections.deque = collections.deque(maxlen=30)
        threading.Thread(target=self._read, args=(self.proc.stdout, self.lines.put), daemon=True).start()
        threading.Thread(target=self._read, args=(self.proc.stderr, self.err.append), daemon=True).start()

    @staticmethod
    def _read(stream, sink) -> None:
        for line in stream:
            sink(line.decode(errors="replace").rstrip("\n"))
        sink(None)

    def expect(self, kind: str, timeout: float) -> Any:
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            try:
                line = self.lines.get(timeout=max(0.0, left))
            except queue.Empty:
                raise RuntimeError(f"{self.args[:4]}: no {kind} within {timeout:.0f} s{self._tail()}") from None
            if line is None:
                raise RuntimeError(f"{self.args[:4]}: exited ({self.proc.poll()}) before {kind}{self._tail()}")
            word, _, rest = line.partition(" ")
            if word == kind:
                return json.loads(rest) if rest else None

    def _tail(self) -> str:
        time.sleep(0.2)
        return ("\n  stderr: " + "\n  ".join(x for x in self.err if x)) if self.err else ""

    def stop(self, timeout: float = 5.0) -> None:
        """Close stdin (the child's cue to stop), then terminate and kill if it lingers."""
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.terminate()
            try:
                self.proc.wait(2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


class Bench:
    def __init__(self, endpoint: str, a: argparse.Namespace):
        self.endpoint, self.a = endpoint, a
        self.children: list[Child] = []

    def spawn(self, *args: str) -> Child:
        child = Child([*args, "--endpoint", self.endpoint])
        self.children.append(child)
        return child

    def stop(self, *children: Child) -> None:
        for c in children:
            c.stop()
            self.children.remove(c)

    def kill_all(self) -> None:
        for c in self.children:
            if c.proc.poll() is None:
                c.proc.kill()
        for c in self.children:
            try:
                c.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                pass
        self.children.clear()

    def latency(self, path: str) -> dict[str, dict]:
        a, ns = self.a, f"bench{uuid.uuid4().hex[:8]}"
        echo = self.spawn("--role", "echo", "--path", path, "--ns", ns)
        out = {}
        try:
            echo.expect("READY", 30)
            ping = self.spawn("--role", "ping", "--path", path, "--ns", ns, "--payloads", ",".join(a.payloads),
                              "--n", str(a.n), "--warm", str(a.warm), "--n-image", str(a.n_image),
                              "--warm-image", str(a.warm_image))
            try:
                for _ in a.payloads:
                    r = ping.expect("RESULT", 120)
                    rtt = np.asarray(r["rtt_ns"], dtype=np.float64) / 1e3
                    out[r["payload"]] = {"bytes": r["bytes"], "rtt_median_us": float(np.median(rtt)),
                                         "rtt_p99_us": float(np.percentile(rtt, 99)), "lost": r["lost"]}
            finally:
                self.stop(ping)
        finally:
            self.stop(echo)
        return out

    def throughput(self, path: str, p: str) -> dict:
        a, ns = self.a, f"bench{uuid.uuid4().hex[:8]}"
        sink = self.spawn("--role", "sink", "--path", path, "--ns", ns, "--payload", p,
                          "--warmup", str(a.warmup), "--window", str(a.window))
        try:
            sink.expect("READY", 30)
            sender = self.spawn("--role", "sender", "--path", path, "--ns", ns, "--payload", p)
            try:
                sender.expect("READY", 30)
                r = sink.expect("RESULT", 30 + a.warmup + a.window)
            finally:
                self.stop(sender)
        finally:
            self.stop(sink)
        return r


def _fmt_us(us: float) -> str:
    return f"{us:7.0f} µs" if us < 10_000 else f"{us / 1000:7.2f} ms"


def main_bench(a: argparse.Namespace) -> int:
    if a.quick:
        a.n, a.warm, a.n_image, a.warm_image = 200, 30, 50, 10
        a.warmup, a.window = 0.3, 1.0
    sizes = {p: len(codec.encode(make_message(p))) for p in a.payloads}
    session, endpoints = bus.open_router(bus.BusConfig(listen=[f"tcp/127.0.0.1:{bus.free_port()}"]))
    bench = Bench(endpoints[0], a)

    def on_term(signum, _frame):
        raise SystemExit(128 + signum)
    signal.signal(signal.SIGTERM, on_term)
    runs: list[dict] = []
    t_start = time.monotonic()
    try:
        for i in range(a.repeat):
            paths = PATHS if i % 2 == 0 else PATHS[::-1]  # alternate who goes first
            lat_paths = paths + (DIAG_PATHS if i % 2 == 0 else DIAG_PATHS[::-1])
            run: dict = {path: {p: {} for p in a.payloads} for path in lat_paths}
            for path in lat_paths:
                print(f"[{i + 1}/{a.repeat}] latency {path} ...", file=sys.stderr, flush=True)
                for p, r in bench.latency(path).items():
                    run[path][p].update(r)
            for p in a.payloads:
                for path in paths:
                    print(f"[{i + 1}/{a.repeat}] throughput {p} {path} ...", file=sys.stderr, flush=True)
                    r = bench.throughput(path, p)
                    run[path][p].update(msgs_s=r["rate"], dropped=r["dropped"])
            runs.append(run)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        bench.kill_all()
        session.close()

    # medians over repeats
    res = {path: {p: {k: statistics.median(run[path][p][k] for run in runs)
                      for k in ("rtt_median_us", "rtt_p99_us", "msgs_s", "dropped")}
                  for p in a.payloads} for path in PATHS}
    res.update({path: {p: {k: statistics.median(run[path][p][k] for run in runs)
                           for k in ("rtt_median_us", "rtt_p99_us")}
                       for p in a.payloads} for path in DIAG_PATHS})
    print()
    print(f"sojourn bus benchmark: {a.repeat} run(s){' (quick)' if a.quick else ''}, "
          f"{os.cpu_count()} CPUs, {time.monotonic() - t_start:.0f} s")
    print(f"latency: {a.n} round trips ({a.n_image} for image) after {a.warm} ({a.warm_image}) warm-up; "
          f"throughput: {a.window:g} s window after {a.warmup:g} s warm-up")
    print()
    print(f"{'payload':<9}{'bytes':>9}  {'path':<9}{'rtt median':>12}{'rtt p99':>12}{'msgs/s':>10}{'MB/s':>9}")
    for p in a.payloads:
        for path in PATHS:
            r = res[path][p]
            print(f"{p:<9}{sizes[p]:>9}  {path:<9}{_fmt_us(r['rtt_median_us']):>12}{_fmt_us(r['rtt_p99_us']):>12}"
                  f"{r['msgs_s']:>10.0f}{r['msgs_s'] * sizes[p] / 1e6:>9.1f}")
    drops = {p: res["sojourn"][p]["dropped"] for p in a.payloads if res["sojourn"][p]["dropped"]}
    if drops:
        print(f"(sojourn sink's own queue dropped: {drops})")
    print()
    print("ratios (sojourn / raw; goals against raw):")
    misses = 0
    for p in a.payloads:
        lat = res["sojourn"][p]["rtt_median_us"] / res["raw"][p]["rtt_median_us"]
        thr = res["sojourn"][p]["msgs_s"] / res["raw"][p]["msgs_s"] if res["raw"][p]["msgs_s"] else float("nan")
        lat_ok = lat <= 1.5
        misses += not lat_ok
        line = f"  {p:<7} latency {lat:5.2f}x  [goal <= 1.5x: {'PASS' if lat_ok else 'MISS'}]   throughput {thr:6.1%}"
        if p == "image":
            thr_ok = thr >= 0.5
            misses += not thr_ok
            line += f"  [goal >= 50%: {'PASS' if thr_ok else 'MISS'}]"
        lat_read = res["sojourn"][p]["rtt_median_us"] / res["raw-read"][p]["rtt_median_us"]
        thr_read = res["sojourn"][p]["msgs_s"] / max(res["raw-read"][p]["msgs_s"], 1e-9)
        print(line)
        print(f"  {'':<7} vs raw-read: latency {lat_read:5.2f}x   throughput {thr_read:6.1%}")
    if a.repeat > 1:
        for i, run in enumerate(runs):
            print(f"  run {i + 1}: " + "  ".join(
                f"{p} lat {run['sojourn'][p]['rtt_median_us'] / run['raw'][p]['rtt_median_us']:.2f}x "
                f"thr {run['sojourn'][p]['msgs_s'] / max(run['raw'][p]['msgs_s'], 1e-9):.0%}" for p in a.payloads))
    print()
    print("where the round trip goes (rtt median, and / raw; each column adds one thing to the one before):")
    steps = ("raw", "raw-read", "parse", "typed", "sojourn")
    print(f"  {'payload':<8}" + "".join(f"{s:>18}" for s in steps))
    for p in a.payloads:
        raw = res["raw"][p]["rtt_median_us"]
        print(f"  {p:<8}" + "".join(f"{res[s][p]['rtt_median_us']:>9.0f} µs {res[s][p]['rtt_median_us'] / raw:4.2f}x"
                                     for s in steps))
    print("  raw-read: + copying each payload out of Zenoh; parse: + parsing the fields and mapping the arrays "
          "(no validation, no message);\n  typed: + sojourn's codec (validated message, encode) in Zenoh's callback; "
          "sojourn: + the plugin runtime")
    print(f"goals: {'all met' if not misses else f'{misses} missed'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer iterations and a 1 s window (a smoke run)")
    ap.add_argument("--repeat", type=int, default=1, metavar="N", help="run N times, report medians")
    ap.add_argument("--payloads", type=lambda s: s.split(","), default=list(PAYLOADS),
                    help="comma-separated subset of small,scan,image")
    ap.add_argument("--n", type=int, default=1000, help="timed round trips (small, scan)")
    ap.add_argument("--warm", type=int, default=100, help="warm-up round trips (small, scan)")
    ap.add_argument("--n-image", type=int, default=300, help="timed round trips (image)")
    ap.add_argument("--warm-image", type=int, default=30, help="warm-up round trips (image)")
    ap.add_argument("--warmup", type=float, default=0.5, help="throughput warm-up, seconds")
    ap.add_argument("--window", type=float, default=3.0, help="throughput window, seconds")
    # internal: children
    ap.add_argument("--role", choices=sorted(ROLES), help=argparse.SUPPRESS)
    ap.add_argument("--path", choices=PATHS + DIAG_PATHS, help=argparse.SUPPRESS)
    ap.add_argument("--endpoint", help=argparse.SUPPRESS)
    ap.add_argument("--ns", help=argparse.SUPPRESS)
    ap.add_argument("--payload", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.role:
        if isinstance(a.payloads, list):
            a.payloads = ",".join(a.payloads)
        _watch_stdin()
        return ROLES[a.role](a)
    unknown = set(a.payloads) - set(PAYLOADS)
    if unknown or a.repeat < 1:
        ap.error(f"unknown payloads {sorted(unknown)}" if unknown else "--repeat must be >= 1")
    return main_bench(a)


if __name__ == "__main__":
    sys.exit(main())
