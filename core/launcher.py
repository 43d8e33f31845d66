"""Runs a launch file: one process per plugin, their logs prefixed, a clean shutdown, a summary.

The launcher owns the run's Zenoh router; every plugin connects to it. Children run in their
own process groups (a terminal's Ctrl-C reaches only the launcher, which then stops them in
order: SIGINT, then SIGTERM, then SIGKILL after timeouts) and get SIGTERM from the kernel if
the launcher itself dies (PR_SET_PDEATHSIG), so no run leaves orphans behind.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

import zenoh

from sojourn.core import bus
from sojourn.core.launch import Launch, PluginSpec

_PR_SET_PDEATHSIG = 1
_COLORS = ["36", "32", "33", "35", "34", "96", "92", "93", "95", "94"]


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def describe_status(code: int | None) -> str:
    if code is None:
        return "running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit {code}"


@dataclass
class _Child:
    spec: PluginSpec
    proc: subprocess.Popen | None = None
    restarts: int = 0
    status: int | None = None
    restart_at: float | None = None
    stats: dict = field(default_factory=dict)
    threads: list[threading.Thread] = field(default_factory=list)


class Launcher:
    def __init__(self, launch: Launch, duration_s: float | None = None, out=None):
        self.launch, self.spec = launch, launch.spec
        self.duration_s, self.startup_timeout_s = duration_s, self.spec.startup_timeout_s
        self.stop_timeouts_s = (self.spec.sigint_timeout_s, self.spec.sigterm_timeout_s)
        self.out = out or sys.stdout
        self._color = self.out.isatty()
        self._print_lock = threading.Lock()
        self._stop_reason: str | None = None
        self._hard = False
        self.children = [_Child(p) for p in self.spec.plugins]
        self.exit_code = 0

    # -- output ----------------------------------------------------------------------------
    def say(self, text: str) -> None:
        self._emit("launch", text, "1")

    def _emit(self, who: str, text: str, color: str) -> None:
        prefix = f"\033[{color}m[{who}]\033[0m" if self._color else f"[{who}]"
        with self._print_lock:
            self.out.write(f"{prefix} {text}\n")
            self.out.flush()

    def _pump(self, child: _Child, stream, color: str) -> None:
        for raw in iter(stream.readline, b""):
            self._emit(child.spec.name, raw.decode(errors="replace").rstrip("\n"), color)
        stream.close()

    # -- life ------------------------------------------------------------------------------
    def run(self) -> int:
        try:
            self.session, endpoints = bus.open_router(self.spec.bus)
        except bus.BusError as e:
            self.say(f"error: {e}")
            return 2
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        self.endpoint = _local_endpoint(endpoints)
        self.say(f"{self.spec.name}: bus on {', '.join(endpoints)}, namespace {self.spec.namespace!r}, "
                 f"{len(self.children)} plugins")
        try:
            for child in self.children:
                self._start(child)
            self._wait_up()
            if self._stop_reason is None:
                self._watch()
        finally:
            self._shutdown()
            for s, handler in previous.items():
                signal.signal(s, handler)
            self.session.close()
        return self.exit_code

    def _on_signal(self, signum: int, _frame) -> None:
        if self._stop_reason is not None and signum == signal.SIGINT:
            self._hard = True  # a second Ctrl-C: stop without waiting
        self._stop_reason = self._stop_reason or signal.Signals(signum).name

    def _start(self, child: _Child) -> None:
        spec = child.spec
        cmd = [sys.executable, "-m", "sojourn.core.cli", "run", spec.plugin, "--name", spec.name,
               "--namespace", self.spec.namespace, "--connect", self.endpoint, "--clock", spec.clock or self.spec.clock,
               "--params-json", json.dumps(spec.params), "--remap-json", json.dumps(spec.remap)]
        env = {**os.environ, **spec.env, "PYTHONUNBUFFERED": "1", bus.ENV_ENDPOINT: self.endpoint,
               bus.ENV_NAMESPACE: self.spec.namespace}
        child.proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, process_group=0, preexec_fn=_die_with_parent)
        child.status, child.restart_at = None, None
        color = _COLORS[self.children.index(child) % len(_COLORS)]
        child.threads = [threading.Thread(target=self._pump, args=(child, s, color), daemon=True)
                         for s in (child.proc.stdout, child.proc.stderr)]
        for t in child.threads:
            t.start()

    def _alive_nodes(self) -> set[str]:
        prefix = f"{self.spec.namespace}/@node/"
        names = set()
        for reply in self.session.liveliness().get(f"{prefix}*", timeout=1.0):
            if reply.ok is not None:
                names.add(str(reply.ok.key_expr)[len(prefix):])
        return names

    def _wait_up(self) -> None:
        t0 = time.monotonic()
        pending = {c.spec.name for c in self.children}
        while pending and self._stop_reason is None:
            pending -= self._alive_nodes()
            for child in self.children:
                if child.spec.name in pending and child.proc.poll() is not None:
                    self._reap(child, during_startup=True)
                    pending.discard(child.spec.name)
            if time.monotonic() - t0 > self.startup_timeout_s:
                self.say(f"error: not up after {self.startup_timeout_s:.0f} s: {', '.join(sorted(pending))}")
                self.exit_code = 1
                self._stop_reason = "startup timeout"
                return
            if pending:
                time.sleep(0.05)
        if self._stop_reason is None:
            self.say(f"all plugins up in {time.monotonic() - t0:.1f} s"
                     + (f"; running for {self.duration_s:g} s" if self.duration_s else "; Ctrl-C to stop"))

    def _watch(self) -> None:
        t_end = time.monotonic() + self.duration_s if self.duration_s else None
        while self._stop_reason is None:
            for child in self.children:
                if child.proc is not None and child.status is None and child.proc.poll() is not None:
                    self._reap(child)
                if child.restart_at is not None and time.monotonic() >= child.restart_at:
                    child.restarts += 1
                    self.say(f"respawning {child.spec.name} (restart {child.restarts})")
                    self._start(child)
            if all(c.status is not None and c.restart_at is None for c in self.children):
                self._stop_reason = "all plugins exited"
            if t_end is not None and time.monotonic() >= t_end:
                self._stop_reason = f"--for {self.duration_s:g} s elapsed"
            time.sleep(0.05)

    def _reap(self, child: _Child, during_startup: bool = False) -> None:
        child.status = child.proc.returncode
        for t in child.threads:
            t.join(timeout=1.0)
        failed = child.status != 0
        self.say(f"plugin {child.spec.name!r} {describe_status(child.status)}"
                 + (" during startup" if during_startup else ""))
        if child.spec.respawn and self._stop_reason is None:
            child.restart_at = time.monotonic() + child.spec.respawn_delay_s
            return
        if failed:
            self.exit_code = 1
        if child.spec.required:
            self._stop_reason = f"required plugin {child.spec.name!r} {describe_status(child.status)}"

    def _collect_stats(self) -> None:
        by_name = {c.spec.name: c for c in self.children}
        for reply in self.session.get(f"{self.spec.namespace}/@node/*", target=zenoh.QueryTarget.ALL, timeout=1.5):
            if reply.ok is None:
                continue
            try:
                info = json.loads(reply.ok.payload.to_string())
            except ValueError:
                continue
            if info.get("name") in by_name:
                by_name[info["name"]].stats = info

    def _shutdown(self) -> None:
        running = [c for c in self.children if c.proc is not None and c.proc.poll() is None]
        if self._stop_reason:
            self.say(f"stopping: {self._stop_reason}")
        if running:
            self._collect_stats()
        for sig, timeout in ((signal.SIGINT, self.stop_timeouts_s[0]), (signal.SIGTERM, self.stop_timeouts_s[1]),
                             (signal.SIGKILL, 5.0)):
            running = [c for c in running if c.proc.poll() is None]
            if not running:
                break
            if sig != signal.SIGINT:
                self.say(f"sending {sig.name} to {', '.join(c.spec.name for c in running)}")
            for c in running:
                try:
                    os.killpg(c.proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and not self._hard and any(c.proc.poll() is None for c in running):
                time.sleep(0.02)
        for c in self.children:
            if c.proc is None:
                continue
            c.proc.wait()
            if c.status is None:
                c.status = c.proc.returncode
                if c.status != 0:
                    self.exit_code = 1
            for t in c.threads:
                t.join(timeout=1.0)
        self._summary()

    def _summary(self) -> None:
        rows = [("plugin", "type", "status", "restarts", "in", "out", "dropped", "invalid")]
        for c in self.children:
            ins = c.stats.get("inputs", {}).values()
            outs = c.stats.get("outputs", {}).values()
            have = bool(c.stats)
            rows.append((c.spec.name, c.spec.plugin, describe_status(c.status), str(c.restarts),
                         str(sum(i["received"] for i in ins)) if have else "-",
                         str(sum(o["published"] for o in outs)) if have else "-",
                         str(sum(i["dropped"] for i in ins)) if have else "-",
                         str(sum(i["invalid"] for i in ins)) if have else "-"))
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        self.say("summary:")
        for r in rows:
            self.say("  " + "  ".join(v.ljust(w) for v, w in zip(r, widths)))
        self.say(f"exit code {self.exit_code}")


def _local_endpoint(endpoints: list[str]) -> str:
    """The endpoint local plugins connect to: loopback when the router listens everywhere."""
    for ep in endpoints:
        if ep.startswith("tcp/127.0.0.1:") or ep.startswith("tcp/localhost:"):
            return ep
    ep = endpoints[0]
    proto, _, rest = ep.partition("/")
    host, _, port = rest.rpartition(":")
    return f"{proto}/127.0.0.1:{port}" if host in ("0.0.0.0", "[::]") else ep
