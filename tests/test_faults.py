"""Faults injected into real runs: plugins killed with SIGKILL (local and on an agent), and a
recorder whose disk fills up. What each costs is in docs/reliability.md."""

from __future__ import annotations

import json
import os
import re
import resource
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import ENV, SOJOURN, Collector, Lines, joined, run_file, wait_for
from sojourn.core import bus, codec
from sojourn.core.recording import read_messages
from sojourn.schemas import Header, LaserScan


def launch(*args: str) -> Lines:
    return Lines(subprocess.Popen([*SOJOURN, *args], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, start_new_session=True))


def node_pid(session, ns: str, name: str) -> int | None:
    for r in session.get(bus.node_token_key(ns, name), timeout=2.0):
        if r.ok is not None:
            return json.loads(r.ok.payload.to_string())["pid"]
    return None


def tf_lookup(session, ns: str, target: str, source: str):
    for r in session.get(f"{ns}/@tf/lookup?target={target};source={source};time=0", timeout=2.0):
        return codec.decode(r.ok.payload.to_bytes()) if r.ok is not None else r.err.payload.to_string()
    return None


def kill_and_time(lines: Lines, pid: int, name: str) -> float:
    """SIGKILL ``pid``; seconds until the launcher reports it with its status."""
    t0 = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    pattern = rf"plugin '{name}'( on host '\w+')? killed by SIGKILL"
    wait_for(lambda: lines.since(t0, pattern), timeout=5, what=f"the launcher reporting {name} killed")
    return lines.since(t0, pattern)[0] - t0


def test_kill_9_is_reported_within_a_second_respawned_and_the_tf_service_carries_on(tmp_path, namespace, port):
    f = run_file(tmp_path, namespace, port, """
        plugins:
          - {name: tf, plugin: tf}
          - name: scanner
            plugin: synthetic_scan
            params: {rate_hz: 20, beams: 30, seed: 4}
            respawn: true
            respawn_delay_s: 0.2
          - {name: relay, plugin: "fixture_plugins:Relay", remap: {out: relayed/scan}, respawn: true, respawn_delay_s: 0.2}
          - {name: monitor, plugin: scan_monitor}
        """)
    lines = launch("launch", str(f))
    try:
        s = joined(port, namespace, "tf", "scanner", "relay", "monitor")
        relayed = Collector(s, f"{namespace}/relayed/scan", LaserScan)
        wait_for(lambda: len(relayed) >= 5, what="scans relayed")
        tf_pid = node_pid(s, namespace, "tf")
        latencies = {}
        for victim in ("relay", "scanner"):
            old = node_pid(s, namespace, victim)
            latencies[victim] = kill_and_time(lines, old, victim)
            wait_for(lambda: lines.since(0, rf"respawning {victim} \(restart 1\)"), timeout=5, what=f"{victim} respawned")
            wait_for(lambda: node_pid(s, namespace, victim) not in (old, None), timeout=15, what=f"the new {victim} up")
            n = len(relayed)
            wait_for(lambda: len(relayed) >= n + 5, timeout=10, what=f"scans flowing again after {victim}'s restart")
        # The TF service was never restarted and serves the restarted scanner's frames.
        assert node_pid(s, namespace, "tf") == tf_pid
        wait_for(lambda: not isinstance(tf_lookup(s, namespace, "odom", "laser"), (str, type(None))), timeout=5,
                 what="odom <- laser from the TF service after the restarts")
        t = tf_lookup(s, namespace, "odom", "laser")
        assert time.time_ns() - t.header.stamp < 1e9  # current, from the new scanner
        s.close()
    finally:
        text = lines.stop()
    print("\nSIGKILL reported after: " + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in latencies.items()))
    assert all(v < 1.0 for v in latencies.values()), latencies
    assert lines.proc.returncode == 0, text  # respawned plugins are not failures
    for name, restarts in (("tf", 0), ("scanner", 1), ("relay", 1), ("monitor", 0)):
        assert re.search(rf"\[launch\]\s+{name}\s+\S+\s+exit 0\s+{restarts}\s", text), (name, text)


def test_kill_9_of_a_required_plugin_on_an_agent_ends_the_run_non_zero(tmp_path, namespace, port):
    agent_port = bus.free_port()
    agent = launch("agent", "--name", "mast", "--listen", f"tcp/127.0.0.1:{agent_port}")
    f = run_file(tmp_path, namespace, port, f"""
        hosts: {{mast: {{connect: [tcp/127.0.0.1:{agent_port}]}}}}
        plugins:
          - {{name: steady, plugin: fixture_plugins:Logger}}
          - {{name: boss, plugin: fixture_plugins:Ticker, host: mast, required: true}}
        """)
    lines = launch("launch", str(f))
    try:
        s = joined(port, namespace, "steady", "boss")
        latency = kill_and_time(lines, node_pid(s, namespace, "boss"), "boss")
        s.close()
        lines.proc.wait(20)
    finally:
        text = lines.stop()
        agent.stop()
    print(f"\nSIGKILL of a plugin on an agent reported after {latency * 1000:.0f} ms")
    assert latency < 1.0
    assert "stopping: required plugin 'boss' killed by SIGKILL" in text, text
    assert lines.proc.returncode == 1, text


def _full_disk_dir(kind: str, tmp_path: Path):
    if kind == "tmpfs":
        d = Path(tempfile.mkdtemp(prefix="sj-full-"))
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(d)], capture_output=True, text=True)
        if r.returncode != 0:
            d.rmdir()
            pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.strip()}); the RLIMIT_FSIZE case covers it")
        return d, None, "No space left on device"

    def limit() -> None:  # in the child: a 256 KiB file size limit, and EFBIG instead of SIGXFSZ
        resource.setrlimit(resource.RLIMIT_FSIZE, (256 * 1024, 256 * 1024))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    return tmp_path, limit, "File too large"


@pytest.mark.parametrize("kind", ["tmpfs", "rlimit"])
def test_recorder_on_a_full_disk_stops_with_a_clear_error_and_keeps_what_it_flushed(tmp_path, router, namespace, kind):
    session, endpoint = router
    d, preexec, reason = _full_disk_dir(kind, tmp_path)
    path = d / "run.mcap"
    rec = None
    try:
        rec = subprocess.Popen([*SOJOURN, "run", "recorder", "--name", "rec", "-n", namespace, "--connect", endpoint,
                                "-p", f"output={path}", "-p", "flush_period_s=0.2"],
                               env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, preexec_fn=preexec)
        out = Lines(rec)
        pub = session.declare_publisher(f"{namespace}/scan")
        wait_for(lambda: pub.matching_status.matching, timeout=15, what="the recorder subscribed")
        rng = np.random.default_rng(7)  # noise, so that the chunks' compression cannot shrink it
        sent = 0
        while rec.poll() is None and sent < 5000:  # ~1.6 KB a message: 256 KiB fill in ~1 s
            msg = LaserScan(header=Header(stamp=sent + 1, frame_id="laser"), angle_min=0.0, angle_max=6.0,
                            angle_increment=0.015, range_min=0.1, range_max=10.0,
                            ranges=rng.uniform(0.5, 10.0, 400).astype(np.float32))
            pub.put(codec.encode(msg))
            sent += 1
            # The first second slowly (~100 KiB over five flushes), so that some flush succeeds
            # before the disk fills however loaded the machine; then fast.
            time.sleep(0.025 if sent <= 40 else 0.005)
        rec.wait(10)
        text = out.stop()
        assert rec.returncode == 1, text
        m = re.search(rf"writing recording {re.escape(str(path))} failed: {reason}\. The file keeps at least the "
                      rf"(\d+) messages flushed before", text)
        assert m, text
        assert "Traceback" not in text, text
        stamps = [msg.header.stamp for *_, msg in read_messages(path)]
        # What the file holds is the start of what was sent, in order and without a gap.
        assert stamps == list(range(1, len(stamps) + 1))
        assert len(stamps) >= int(m.group(1)) > 0
        assert len(stamps) < sent
        print(f"\n{kind}: {sent} sent, {len(stamps)} readable in {path.stat().st_size} bytes; the recorder said:\n{text}")
    finally:
        if rec is not None and rec.poll() is None:
            rec.kill()
            rec.wait()
        if kind == "tmpfs":
            subprocess.run(["umount", str(d)], capture_output=True)
            d.rmdir()


def test_a_signal_during_another_signals_handling_cannot_deadlock_the_node():
    """A node's signal handler takes no lock: Python may run it inside any bytecode of the main
    thread, also inside an earlier handler's Event.set() (a node that never exited after SIGINT
    and its launcher's SIGTERM was found hanging there). Held here: the stop event's lock."""
    import threading

    from fixture_plugins import Ticker
    from sojourn.core import node
    from sojourn.core.node import NodeRuntime

    rt = NodeRuntime(Ticker, "t", Ticker.Params(), namespace="sig")
    saved = signal.getsignal(signal.SIGINT)
    try:
        rt._install_signal_handlers(signal.SIGINT)
        handler = signal.getsignal(signal.SIGINT)
        with rt._stop._cond:                      # as if interrupted inside Event.set()
            done = threading.Event()
            threading.Thread(target=lambda: (handler(signal.SIGINT, None), done.set()), daemon=True).start()
            assert done.wait(2.0), "the signal handler waited for a lock"
        assert rt._ready.get(timeout=1.0) is node._SIGNALLED and rt._signalled   # the main loop stops on it
    finally:
        signal.signal(signal.SIGINT, saved)


def test_a_flag_is_an_event_whose_set_a_signal_handler_may_call():
    """The tools' and the agent's stop: set from a real signal, from another thread, and waited on."""
    import threading

    from sojourn.core.signals import Flag, stop_on_signals

    flag = Flag()
    assert not flag.is_set() and flag.wait(0.05) is False
    restore = stop_on_signals(flag, (signal.SIGUSR1,))
    try:
        woken = []
        waiters = [threading.Thread(target=lambda: woken.append(flag.wait(5.0))) for _ in range(2)]
        for t in waiters:
            t.start()
        os.kill(os.getpid(), signal.SIGUSR1)
        for t in waiters:
            t.join(5.0)
        assert flag.is_set() and woken == [True, True] and flag.wait(0) is True
    finally:
        restore()
    assert signal.getsignal(signal.SIGUSR1) is signal.SIG_DFL
