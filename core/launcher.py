"""Runs a launch file: one process per plugin, their logs prefixed, a clean shutdown, a summary.

The launcher owns the run's Zenoh router; every local plugin connects to it. Children run in
their own process groups (a terminal's Ctrl-C reaches only the launcher, which then stops them in
order: SIGINT, then SIGTERM, then SIGKILL after timeouts) and get SIGTERM from the kernel if
the launcher itself dies (PR_SET_PDEATHSIG), so no run leaves orphans behind.

A plugin with ``host: NAME`` is run by the agent of that computer (core/agent.py) and seen here
through the same few process methods (poll, signal, wait) as a local one; its output comes back
over the bus with its prefix. When an agent's liveliness token goes (its link is lost) the
launcher says so and names the plugins it can no longer see; when it comes back, it asks the
agent what happened to them meanwhile.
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
from sojourn.core.threads import plugin_env

_PR_SET_PDEATHSIG = 1
_COLORS = ["36", "32", "33", "35", "34", "96", "92", "93", "95", "94"]


def die_with_parent() -> None:  # runs in the child between fork and exec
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


def plugin_command(plugin: str, name: str, namespace: str, endpoint: str, clock: str,
                   params: dict, remap: dict) -> list[str]:
    return [sys.executable, "-m", "sojourn.core.cli", "run", plugin, "--name", name, "--namespace", namespace,
            "--connect", endpoint, "--clock", clock, "--params-json", json.dumps(params),
            "--remap-json", json.dumps(remap)]


def plugin_environ(env: dict[str, str], endpoint: str, namespace: str, host: str) -> dict[str, str]:
    """The environment a plugin process starts with, here or on an agent's computer: this one's,
    one thread per compute library (``core/threads.py``), the launch file's ``env:``, the bus."""
    return {**plugin_env(env), "PYTHONUNBUFFERED": "1", bus.ENV_ENDPOINT: endpoint, bus.ENV_NAMESPACE: namespace,
            bus.ENV_HOST: host}


class _Local(subprocess.Popen):
    def signal_group(self, sig: signal.Signals) -> None:
        try:
            os.killpg(self.pid, sig)
        except ProcessLookupError:
            pass


class _Remote:
    """A plugin that a host's agent runs, with the methods of a local process the launcher uses.
    ``returncode`` is set by the agent's exit message (or by asking the agent after a lost link)."""

    def __init__(self, session: zenoh.Session, host: str, namespace: str, name: str, pid: int):
        self.session, self.host, self.namespace, self.name, self.pid = session, host, namespace, name, pid
        self.returncode: int | None = None
        self.exited = threading.Event()

    def poll(self) -> int | None:
        return self.returncode

    def set_exit(self, status: int) -> None:
        if self.returncode is None:
            self.returncode = status
            self.exited.set()

    def signal_group(self, sig: signal.Signals) -> None:
        request = json.dumps({"namespace": self.namespace, "name": self.name, "signal": sig.name})
        for _ in self.session.get(bus.agent_key(self.host, "signal"), payload=request, timeout=1.0):
            pass

    def wait(self, timeout: float | None = None) -> int | None:
        self.exited.wait(timeout)
        return self.returncode


@dataclass
class _Child:
    spec: PluginSpec
    proc: _Local | _Remote | None = None
    restarts: int = 0
    status: int | None = None
    restart_at: float | None = None
    stats: dict = field(default_factory=dict)
    threads: list[threading.Thread] = field(default_factory=list)
    unreachable: bool = False  # its host was lost and the run ended before it came back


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
        self.hosts = sorted({p.host for p in self.spec.plugins if p.host is not None})
        self.hosts_up: set[str] = set()
        self.hosts_lost: set[str] = set()
        self._remote_exits: dict[tuple, int] = {}  # (host, name, pid) -> status, as the agents report them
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
        cfg = self.spec.bus
        agents = [ep for h in self.hosts for ep in self.spec.hosts[h].connect]
        cfg = cfg.model_copy(update={"connect": list(cfg.connect) + [ep for ep in agents if ep not in cfg.connect]})
        try:
            self.session, endpoints = bus.open_router(cfg)
        except bus.BusError as e:
            self.say(f"error: {e}")
            return 2
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        self.endpoint = local_endpoint(endpoints)
        self._token = self.session.liveliness().declare_token(bus.launcher_token_key(self.spec.namespace))
        self.say(f"{self.spec.name}: bus on {', '.join(endpoints)}, namespace {self.spec.namespace!r}, "
                 f"{len(self.children)} plugins" + (f" ({', '.join(self._placement())})" if self.hosts else ""))
        try:
            if self.hosts:
                self._join_hosts()
            for child in self.children:
                if self._stop_reason is None:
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

    # -- other computers -------------------------------------------------------------------
    def _placement(self) -> list[str]:
        return [f"{h}: {', '.join(c.spec.name for c in self.children if c.spec.host == h)}" for h in self.hosts]

    def _join_hosts(self) -> None:
        """Follow the agents' tokens, exits and output; wait until every host used answers."""
        s = self.session
        self._subs = [s.liveliness().declare_subscriber(bus.agent_key("*"), self._on_agent, history=True),
                      s.declare_subscriber(bus.agent_key("*", "exit"), self._on_remote_exit),
                      s.declare_subscriber(bus.agent_key("*", "out"), self._on_remote_out)]
        t0 = time.monotonic()
        missing = list(self.hosts)
        while missing and self._stop_reason is None:
            missing = [h for h in self.hosts if h not in self.hosts_up
                       and time.monotonic() - t0 < self.spec.hosts[h].timeout_s]
            if not missing:
                break
            time.sleep(0.05)
        absent = [h for h in self.hosts if h not in self.hosts_up]
        for h in absent:
            where = self.spec.hosts[h].connect
            self.say(f"error: host {h!r} (plugins {', '.join(c.spec.name for c in self.children if c.spec.host == h)}): "
                     f"no agent answered on {bus.agent_key(h)} within {self.spec.hosts[h].timeout_s:g} s; "
                     f"run `sojourn agent --name {h}` there and check that "
                     + (f"it listens on {', '.join(where)}" if where else "it connects to this launcher's endpoints"))
        if absent and self._stop_reason is None:
            self.exit_code = 2
            self._stop_reason = f"unreachable host{'s' if len(absent) > 1 else ''} {', '.join(absent)}"

    def _host_of(self, key: str) -> str:
        return key[len(bus.AGENT_ROOT) + 1:].split("/", 1)[0]

    def _on_agent(self, sample: zenoh.Sample) -> None:  # Zenoh thread
        host = self._host_of(str(sample.key_expr))
        if host not in self.hosts:
            return
        if sample.kind == zenoh.SampleKind.PUT:
            self.hosts_up.add(host)
            if host in self.hosts_lost:
                self.hosts_lost.discard(host)
                self.say(f"host {host!r} is back")
                threading.Thread(target=self._reconcile, args=(host,), daemon=True).start()
        else:
            self.hosts_up.discard(host)
            self.hosts_lost.add(host)
            names = [c.spec.name for c in self.children if c.spec.host == host and c.status is None]
            self.say(f"error: host {host!r} lost (its agent is unreachable); plugins out of reach: "
                     f"{', '.join(names) or 'none'}")

    def _reconcile(self, host: str) -> None:
        """After a lost link: the exits the agent reported meanwhile never arrived; ask for them."""
        rows = None
        for _ in range(5):   # a link that just came back may drop the first query: no answer is no news
            for reply in self.session.get(bus.agent_key(host, "list"), timeout=2.0):
                if reply.ok is not None:
                    rows = json.loads(reply.ok.payload.to_string())
            if rows is not None:
                break
        if rows is None:
            self.say(f"host {host!r} is back but does not answer for its plugins yet; they are taken to run on")
            return
        known = {(r["namespace"], r["name"], r["pid"]): r["status"] for r in rows}
        for c in self.children:
            p = c.proc
            if isinstance(p, _Remote) and p.host == host and p.returncode is None:
                key = (p.namespace, p.name, p.pid)
                if key not in known:
                    self.say(f"plugin {c.spec.name!r} is no longer known to host {host!r} (its agent restarted?)")
                    p.set_exit(255)
                elif known[key] is not None:
                    p.set_exit(known[key])

    def _remote(self, host: str, name: str, pid: int | None = None) -> _Remote | None:
        for c in self.children:
            p = c.proc
            if isinstance(p, _Remote) and p.host == host and p.name == name and (pid is None or p.pid == pid):
                return p
        return None

    def _on_remote_exit(self, sample: zenoh.Sample) -> None:  # Zenoh thread
        try:
            row = json.loads(sample.payload.to_string())
        except ValueError:
            return
        if row.get("namespace") == self.spec.namespace and row.get("status") is not None:
            host = self._host_of(str(sample.key_expr))
            with self._print_lock:  # an exit can come before the start's reply is handled
                self._remote_exits[(host, row.get("name"), row.get("pid"))] = int(row["status"])
            p = self._remote(host, row.get("name"), row.get("pid"))
            if p is not None:
                p.set_exit(int(row["status"]))

    def _on_remote_out(self, sample: zenoh.Sample) -> None:  # Zenoh thread
        try:
            row = json.loads(sample.payload.to_string())
        except ValueError:
            return
        if row.get("namespace") == self.spec.namespace:
            child = next((c for c in self.children if c.spec.name == row.get("name")), None)
            if child is not None:
                color = _COLORS[self.children.index(child) % len(_COLORS)]
                self._emit(f"{child.spec.name}@{child.spec.host}", str(row.get("line", "")), color)

    def _start_remote(self, child: _Child) -> None:
        spec, host = child.spec, child.spec.host
        request = json.dumps({"namespace": self.spec.namespace, "name": spec.name, "plugin": spec.plugin,
                              "params": spec.params, "remap": spec.remap, "env": spec.env,
                              "clock": spec.clock or self.spec.clock})
        error = f"no answer from the agent of host {host!r}"
        for reply in self.session.get(bus.agent_key(host, "start"), payload=request, timeout=5.0):
            if reply.ok is not None:
                pid = json.loads(reply.ok.payload.to_string())["pid"]
                child.proc = _Remote(self.session, host, self.spec.namespace, spec.name, pid)
                with self._print_lock:
                    status = self._remote_exits.get((host, spec.name, pid))
                if status is not None:
                    child.proc.set_exit(status)
                return
            error = reply.err.payload.to_string()
        self.say(f"error: cannot start {spec.name!r} on host {host!r}: {error}")
        child.proc = _Remote(self.session, host, self.spec.namespace, spec.name, -1)
        child.proc.set_exit(255)

    def _on_signal(self, signum: int, _frame) -> None:
        if self._stop_reason is not None and signum == signal.SIGINT:
            self._hard = True  # a second Ctrl-C: stop without waiting
        self._stop_reason = self._stop_reason or signal.Signals(signum).name

    def _start(self, child: _Child) -> None:
        spec = child.spec
        child.status, child.restart_at, child.threads = None, None, []
        if spec.host is not None:
            self._start_remote(child)
            return
        cmd = plugin_command(spec.plugin, spec.name, self.spec.namespace, self.endpoint, spec.clock or self.spec.clock,
                             spec.params, spec.remap)
        env = plugin_environ(spec.env, self.endpoint, self.spec.namespace, bus.host_name())
        child.proc = _Local(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, process_group=0, preexec_fn=die_with_parent)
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
        where = f" on host {child.spec.host!r}" if child.spec.host else ""
        self.say(f"plugin {child.spec.name!r}{where} {describe_status(child.status)}"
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
                c.proc.signal_group(sig)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and not self._hard and any(c.proc.poll() is None for c in running):
                time.sleep(0.02)
        for c in self.children:
            if c.proc is None:
                continue
            c.proc.wait(timeout=2.0) if isinstance(c.proc, _Remote) else c.proc.wait()
            if c.status is None:
                c.status = c.proc.returncode
                c.unreachable = c.status is None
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
            status = (f"unreachable (host {c.spec.host})" if c.unreachable else
                      "not started" if c.proc is None else describe_status(c.status))
            rows.append((c.spec.name + (f"@{c.spec.host}" if c.spec.host else ""), c.spec.plugin, status, str(c.restarts),
                         str(sum(i["received"] for i in ins)) if have else "-",
                         str(sum(o["published"] for o in outs)) if have else "-",
                         str(sum(i["dropped"] for i in ins)) if have else "-",
                         str(sum(i["invalid"] for i in ins)) if have else "-"))
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        self.say("summary:")
        for r in rows:
            self.say("  " + "  ".join(v.ljust(w) for v, w in zip(r, widths)))
        self.say(f"exit code {self.exit_code}")


def local_endpoint(endpoints: list[str]) -> str:
    """The endpoint local plugins connect to: loopback when the router listens everywhere."""
    for ep in endpoints:
        if ep.startswith("tcp/127.0.0.1:") or ep.startswith("tcp/localhost:"):
            return ep
    ep = endpoints[0]
    proto, _, rest = ep.partition("/")
    host, _, port = rest.rpartition(":")
    return f"{proto}/127.0.0.1:{port}" if host in ("0.0.0.0", "[::]") else ep
