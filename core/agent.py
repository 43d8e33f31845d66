"""`sojourn agent`: runs plugins on one computer of the rover for a launcher on another.

Each computer runs one agent. The agent is that computer's Zenoh router: the plugins it starts
connect to it over loopback, and it links to the other computers' routers (the launcher's, other
agents') through the endpoints it listens on or connects to. A launcher drives it with queries
under ``@sojourn/agent/<host>/`` (agents serve every namespace, so their keys are outside all):

    start    {namespace, name, plugin, params, remap, env, clock}  ->  {"pid": N}  (or an error reply)
    signal   {namespace, name, signal}                              ->  {"sent": true|false}
    list                                                            ->  [{namespace, name, pid, status}, ...]

and it publishes ``exit`` ({namespace, name, pid, status}) when a plugin ends and ``out``
({namespace, name, line}) for each line a plugin prints. Its liveliness token
``@sojourn/agent/<host>`` tells launchers it is reachable.

A dropped link does not stop anything: a few seconds of lost radio must not stop the rover. The
agent stops a run's plugins only when the launcher of that run has been unreachable for
``orphan_timeout_s`` (the launcher's token ``<namespace>/@launcher`` is gone), so a launcher that
died does not leave them running for ever.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import zenoh
from pydantic import BaseModel, ConfigDict, Field

from sojourn.core import bus
from sojourn.core.bus import BusConfig
from sojourn.core.signals import Flag, stop_on_signals


class AgentConfig(BaseModel):
    """An agent's YAML file (``sojourn agent --config FILE``)."""

    model_config = ConfigDict(extra="forbid")
    name: str = Field(description="this computer's name, as launch files' `host:` and `hosts:` give it")
    bus: BusConfig = Field(default_factory=BusConfig, description="endpoints, TLS and access control")
    orphan_timeout_s: float = Field(30.0, gt=0, description="stop a run's plugins when its launcher has been "
                                    "unreachable this long")
    stop_timeouts_s: tuple[float, float] = Field((5.0, 3.0), description="on stop, SIGINT then SIGTERM wait this "
                                                 "long each before the next signal")


@dataclass
class _Plugin:
    namespace: str
    name: str
    proc: subprocess.Popen
    status: int | None = None
    threads: list[threading.Thread] = field(default_factory=list)

    def row(self) -> dict[str, Any]:
        return {"namespace": self.namespace, "name": self.name, "pid": self.proc.pid, "status": self.status}


class Agent:
    def __init__(self, cfg: AgentConfig, out=None):
        self.cfg, self.name = cfg, bus.check_name(cfg.name, "host name")
        self.out = out or sys.stdout
        self.plugins: dict[tuple[str, str], _Plugin] = {}
        self._requests: queue.SimpleQueue = queue.SimpleQueue()  # (verb, query): served on the main thread
        self._stop = Flag()
        self._lock = threading.Lock()
        self._launchers: set[str] = set()  # namespaces whose launcher is reachable
        self._gone_since: dict[str, float] = {}

    def say(self, text: str) -> None:
        with self._lock:
            self.out.write(f"[agent {self.name}] {text}\n")
            self.out.flush()

    def run(self) -> int:
        try:
            self.session, endpoints = bus.open_router(self.cfg.bus)
        except bus.BusError as e:
            self.say(f"error: {e}")
            return 2
        from sojourn.core.launcher import local_endpoint
        self.endpoint = local_endpoint(endpoints)
        stop_on_signals(self._stop)
        s = self.session
        # Queries are served on the main thread: forking from Zenoh's threads is unsafe.
        self._queryables = [s.declare_queryable(bus.agent_key(self.name, verb), lambda q, v=verb: self._requests.put((v, q)))
                            for verb in ("start", "signal", "list")]
        self._exit_pub = s.declare_publisher(bus.agent_key(self.name, "exit"))
        self._out_pub = s.declare_publisher(bus.agent_key(self.name, "out"))
        self._launcher_sub = s.liveliness().declare_subscriber("**/@launcher", self._on_launcher, history=True)
        self._token = s.liveliness().declare_token(bus.agent_key(self.name))
        self.say(f"up on {', '.join(endpoints)}; plugins connect to {self.endpoint}")
        try:
            while not self._stop.is_set():
                try:
                    verb, query = self._requests.get(timeout=0.05)
                    self._serve(verb, query)
                    del query  # the querier's get() ends only once the query is dropped
                except queue.Empty:
                    pass
                self._reap()
                self._stop_orphans()
        finally:
            self._stop_all()
            self._token.undeclare()
            self.session.close()
        return 0

    # -- requests --------------------------------------------------------------------------
    def _serve(self, verb: str, query: zenoh.Query) -> None:
        try:
            request = json.loads(query.payload.to_string()) if query.payload is not None else {}
            answer = getattr(self, f"_{verb}")(request)
        except (ValueError, KeyError, TypeError, OSError) as e:
            query.reply_err(f"agent {self.name}: {verb} failed: {e}")
            return
        query.reply(query.key_expr, json.dumps(answer))

    def _start(self, r: dict[str, Any]) -> dict[str, Any]:
        from sojourn.core.launcher import die_with_parent, plugin_command, plugin_environ
        ns, name = r["namespace"], bus.check_name(r["name"], "plugin name")
        old = self.plugins.get((ns, name))
        if old is not None and old.proc.poll() is None:
            raise ValueError(f"plugin {name!r} of namespace {ns!r} is already running (pid {old.proc.pid})")
        cmd = plugin_command(r["plugin"], name, ns, self.endpoint, r.get("clock", "wall"),
                             r.get("params", {}), r.get("remap", {}))
        env = plugin_environ({k: str(v) for k, v in r.get("env", {}).items()}, self.endpoint, ns, self.name)
        proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, process_group=0, preexec_fn=die_with_parent)
        p = _Plugin(ns, name, proc)
        p.threads = [threading.Thread(target=self._pump, args=(p, stream), daemon=True) for stream in (proc.stdout, proc.stderr)]
        for t in p.threads:
            t.start()
        self.plugins[(ns, name)] = p
        self._gone_since.pop(ns, None)
        self.say(f"started {ns}/{name} ({r['plugin']}), pid {proc.pid}")
        return {"pid": proc.pid}

    def _signal(self, r: dict[str, Any]) -> dict[str, Any]:
        p = self.plugins.get((r["namespace"], r["name"]))
        if p is None or p.proc.poll() is not None:
            return {"sent": False}
        try:
            os.killpg(p.proc.pid, signal.Signals[r["signal"]])
        except ProcessLookupError:
            return {"sent": False}
        return {"sent": True}

    def _list(self, _r: dict[str, Any]) -> list[dict[str, Any]]:
        return [p.row() for p in self.plugins.values()]

    # -- plugins -----------------------------------------------------------------------------
    def _pump(self, p: _Plugin, stream) -> None:
        for raw in iter(stream.readline, b""):
            line = raw.decode(errors="replace").rstrip("\n")
            with self._lock:
                self.out.write(f"[{p.namespace}/{p.name}] {line}\n")
                self.out.flush()
            try:
                self._out_pub.put(json.dumps({"namespace": p.namespace, "name": p.name, "line": line}))
            except zenoh.ZError:
                pass  # the session is closing
        stream.close()

    def _reap(self) -> None:
        for p in self.plugins.values():
            if p.status is None and p.proc.poll() is not None:
                p.status = p.proc.returncode
                for t in p.threads:
                    t.join(timeout=1.0)
                from sojourn.core.launcher import describe_status
                self.say(f"{p.namespace}/{p.name} {describe_status(p.status)}")
                self._exit_pub.put(json.dumps(p.row()))

    def _on_launcher(self, sample: zenoh.Sample) -> None:  # Zenoh thread
        ns = str(sample.key_expr).rsplit("/@launcher", 1)[0]
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._launchers.add(ns)
                self._gone_since.pop(ns, None)
            else:
                self._launchers.discard(ns)
                self._gone_since[ns] = time.monotonic()

    def _stop_orphans(self) -> None:
        now = time.monotonic()
        running = {p.namespace for p in self.plugins.values() if p.status is None}
        for ns in running:
            with self._lock:
                if ns in self._launchers:
                    continue
                since = self._gone_since.setdefault(ns, now)
            if now - since > self.cfg.orphan_timeout_s:
                self.say(f"the launcher of {ns!r} has been unreachable for {self.cfg.orphan_timeout_s:g} s: "
                         f"stopping its plugins")
                self._stop_plugins([p for p in self.plugins.values() if p.namespace == ns])
                self._gone_since.pop(ns, None)

    def _stop_all(self) -> None:
        self._stop_plugins(list(self.plugins.values()))

    def _stop_plugins(self, plugins: list[_Plugin]) -> None:
        for sig, timeout in ((signal.SIGINT, self.cfg.stop_timeouts_s[0]), (signal.SIGTERM, self.cfg.stop_timeouts_s[1]),
                             (signal.SIGKILL, 5.0)):
            running = [p for p in plugins if p.proc.poll() is None]
            if not running:
                break
            for p in running:
                try:
                    os.killpg(p.proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and any(p.proc.poll() is None for p in running):
                time.sleep(0.02)
        self._reap()
