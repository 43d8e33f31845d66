"""Shared fixtures: a real Zenoh router per test on a free loopback port, and helpers that run
real `sojourn` processes."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
import uuid
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh

from sojourn.core import bus, codec

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
SOJOURN = [sys.executable, "-m", "sojourn.core.cli"]
# Subprocesses import the fixture plugins in tests/ as `fixture_plugins:Name`.
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(TESTS), os.environ.get("PYTHONPATH")])),
       "PYTHONUNBUFFERED": "1"}


@pytest.fixture
def namespace() -> str:
    return f"t{uuid.uuid4().hex[:8]}"


@pytest.fixture
def router():
    """An in-process router on a free port; yields (session, endpoint)."""
    session, endpoints = bus.open_router(bus.BusConfig(listen=[f"tcp/127.0.0.1:{bus.free_port()}"]))
    yield session, endpoints[0]
    session.close()


@pytest.fixture
def peer(router):
    s = bus.open_peer(router[1])
    yield s
    s.close()


def write_launch(tmp_path: Path, body: str, name: str = "launch.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(body).lstrip())
    return path


def sojourn(*args: str, timeout: float = 60, **kw) -> subprocess.CompletedProcess:
    """Run the CLI to completion; stdout and stderr merged into .stdout."""
    return subprocess.run([*SOJOURN, *args], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, timeout=timeout, **kw)


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([*SOJOURN, *args], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def wait_for(predicate, timeout: float = 10.0, interval: float = 0.02, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture
def port() -> int:
    return bus.free_port()


class GroundTruth:
    """Broadcasts parent → child on TF at ``hz``, as the simulator does, until ``stop()``."""

    def __init__(self, session, namespace: str, pose, hz: float = 50.0, parent: str = "world",
                 child: str = "base_link_truth"):
        from sojourn.core.tf import TfBroadcaster, to_msg
        truth, self._stop = TfBroadcaster(session, namespace, "truth"), threading.Event()

        def broadcast() -> None:
            while not self._stop.is_set():
                truth.send(to_msg(parent, child, time.time_ns(), pose))
                time.sleep(1.0 / hz)
        self._thread = threading.Thread(target=broadcast, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def run_file(tmp_path, namespace: str, port: int | str, body: str):
    """A launch file for this test's namespace and port; ``body`` holds the rest (plugins, ...)."""
    return write_launch(tmp_path, f"namespace: {namespace}\nbus: {{listen: [tcp/127.0.0.1:{port}]}}\n"
                        + textwrap.dedent(body).lstrip())


class Collector:
    """Subscribes to a key and keeps the decoded messages."""

    def __init__(self, session: zenoh.Session, key: str, msg_type):
        self.items: list = []
        self.lock = threading.Lock()
        self.sub = session.declare_subscriber(key, lambda s: self._add(codec.decode(s.payload.to_bytes(), msg_type)))

    def _add(self, msg) -> None:
        with self.lock:
            self.items.append(msg)

    def __len__(self) -> int:
        with self.lock:
            return len(self.items)


def stop_launcher(proc, sig=signal.SIGINT, timeout=20) -> str:
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=timeout)
    return out


def _try_open(endpoint):
    try:
        return bus.open_peer(endpoint)
    except bus.BusError:
        return None


def joined(port: int, namespace: str, *nodes: str) -> zenoh.Session:
    """A peer session on a launcher's bus, once the named nodes are up."""
    session = wait_for(lambda: _try_open(f"tcp/127.0.0.1:{port}"), timeout=15, what="the launcher's bus")
    wait_for(lambda: set(nodes) <= alive_nodes(session, namespace), timeout=30, what=f"{', '.join(nodes)} up")
    return session


class Launched:
    """A launch file's run joined by the test: ``proc`` (the launcher), ``session`` (a peer on its
    bus), ``out`` (the launcher's output, once it ended)."""

    def __init__(self, proc: subprocess.Popen, namespace: str):
        self.proc, self.namespace = proc, namespace
        self.session: zenoh.Session | None = None
        self.out: str | None = None
        self._deferred: list = []

    def defer(self, stop) -> None:
        """Call ``stop`` on leaving, before the session closes (last deferred, first called)."""
        self._deferred.append(stop)

    def finish(self, timeout: float) -> str:
        """Wait for the run to end by itself; its output."""
        self.out = self.proc.communicate(timeout=timeout)[0]
        return self.out


@contextmanager
def launched(tmp_path, namespace: str, port: int, body: str, *nodes: str):
    """Launch ``body`` (see run_file) and join its bus once ``nodes`` are up; on leaving, close the
    session and stop the launcher (SIGINT) unless it ended already, keeping its output."""
    run = Launched(start("launch", str(run_file(tmp_path, namespace, port, body))), namespace)
    try:
        run.session = joined(port, namespace, *nodes)
        yield run
    finally:
        for stop in reversed(run._deferred):
            stop()
        if run.session is not None:
            run.session.close()
        if run.out is None:
            run.out = stop_launcher(run.proc) if run.proc.poll() is None else run.proc.communicate()[0]


def alive_nodes(session, ns) -> set[str]:
    return {str(r.ok.key_expr).rsplit("/", 1)[1] for r in session.liveliness().get(f"{ns}/@node/*", timeout=1.0) if r.ok}


class Lines:
    """Reads a process's output on a thread and keeps each line with its arrival time (for
    tests that time what a launcher or agent reports)."""

    def __init__(self, proc: subprocess.Popen):
        self.proc, self.lines, self.lock = proc, [], threading.Lock()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        for line in iter(self.proc.stdout.readline, ""):
            with self.lock:
                self.lines.append((time.monotonic(), line.rstrip("\n")))

    def text(self) -> str:
        with self.lock:
            return "\n".join(line for _, line in self.lines)

    def since(self, t: float, pattern: str) -> list[float]:
        with self.lock:
            return [ts for ts, line in self.lines if ts >= t and re.search(pattern, line)]

    def stop(self, timeout: float = 20) -> str:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.thread.join(timeout=5)
        return self.text()
