"""Real processes over real Zenoh: a graph launched from YAML, faults, shutdown, no orphans."""

from __future__ import annotations

import json
import time

import numpy as np
import psutil
import pytest
import zenoh

from conftest import Collector, joined, run_file, sojourn, start, stop_launcher, wait_for, write_launch
from sojourn.core import bus, codec
from sojourn.core.tf import TfListener
from sojourn.schemas import Clock, Image, LaserScan, PoseStamped

GRAPH = """
name: graph
namespace: {ns}
bus: {{listen: [tcp/127.0.0.1:{port}]}}
sigint_timeout_s: 3
plugins:
  - {{name: tf, plugin: tf}}
  - name: scanner
    plugin: synthetic_scan
    params: {{rate_hz: 20, beams: 180, seed: 3}}
  - name: monitor
    plugin: scan_monitor
  - name: relay
    plugin: fixture_plugins:Relay
    remap: {{out: relayed/scan}}
"""


def node_info(session: zenoh.Session, ns: str, name: str) -> dict:
    for r in session.get(bus.node_token_key(ns, name), timeout=2.0):
        if r.ok is not None:
            return json.loads(r.ok.payload.to_string())
    raise AssertionError(f"node {name} did not answer")


def descendants(proc) -> list[psutil.Process]:
    return psutil.Process(proc.pid).children(recursive=True)


@pytest.fixture
def graph(tmp_path, namespace, port):
    f = write_launch(tmp_path, GRAPH.format(ns=namespace, port=port))
    proc = start("launch", str(f))
    endpoint = f"tcp/127.0.0.1:{port}"
    session = joined(port, namespace, "tf", "scanner", "monitor", "relay")
    yield proc, session, namespace, endpoint
    session.close()
    if proc.poll() is None:
        proc.kill()
        proc.communicate()


def test_graph_from_yaml_messages_tf_tools_and_clean_stop(graph):
    proc, session, ns, endpoint = graph
    relayed = Collector(session, f"{ns}/relayed/scan", LaserScan)
    nearest = Collector(session, f"{ns}/nearest", PoseStamped)
    wait_for(lambda: len(relayed) >= 5 and len(nearest) >= 5, timeout=10, what="relayed scans and nearest points")
    scan = relayed.items[-1]
    assert isinstance(scan, LaserScan) and scan.ranges.dtype == np.float32 and len(scan.ranges) == 180
    assert scan.header.frame_id == "laser"
    # The nearest point lies inside the 10 × 6 m room, in odom.
    p = nearest.items[-1]
    assert p.header.frame_id == "odom" and abs(p.pose.position.x) <= 5.05 and abs(p.pose.position.y) <= 3.05

    # TF through the service, and through a client's local buffer (which catches up on statics).
    listener = TfListener(session, ns)
    tf = listener.lookup("odom", "laser", 0, timeout_s=3.0)
    assert np.isclose(tf.translation[2], 0.3)  # laser height from the static base_link -> laser
    out = sojourn("tf", "lookup", "odom", "laser", "-n", ns, "--connect", endpoint)
    assert out.returncode == 0 and "translation" in out.stdout, out.stdout
    out = sojourn("tf", "-n", ns, "--connect", endpoint)
    assert "odom" in out.stdout and "laser  (static)" in out.stdout, out.stdout
    out = sojourn("tf", "lookup", "odom", "nowhere", "-n", ns, "--connect", endpoint)
    assert out.returncode == 1 and "nowhere" in out.stdout and "base_link" in out.stdout

    # ROS-like tools.
    out = sojourn("node", "list", "--connect", endpoint)
    assert all(f"{ns}/{n}" in out.stdout for n in ("tf", "scanner", "monitor", "relay")), out.stdout
    # `node info` (rosnode info): the scanner's wiring with counts, its timer and its params.
    out = sojourn("node", "info", "scanner", "-n", ns, "--connect", endpoint)
    assert out.returncode == 0, out.stdout
    assert "plugin: synthetic_scan" in out.stdout and f"{ns}/scan" in out.stdout and "published" in out.stdout
    assert "every 0.05 s" in out.stdout and "rate_hz: 20" in out.stdout and "beams: 180" in out.stdout, out.stdout
    monitor = sojourn("node", "info", f"{ns}/monitor", "--connect", endpoint).stdout
    received = [int(w) for line in monitor.splitlines() if f"{ns}/scan" in line
                for a, w in zip(line.split(), line.split()[1:]) if a == "received"]
    assert received and received[0] > 0, monitor
    out = sojourn("node", "info", "nobody", "-n", ns, "--connect", endpoint)
    assert out.returncode == 1 and "no node named 'nobody'" in out.stdout and f"{ns}/relay" in out.stdout, out.stdout
    out = sojourn("topic", "list", "--connect", endpoint)
    assert f"{ns}/scan" in out.stdout and "sojourn/LaserScan" in out.stdout and f"{ns}/tf " in out.stdout
    out = sojourn("topic", "echo", f"{ns}/odom", "-c", "1", "--connect", endpoint, timeout=20)
    assert "child_frame_id: 'base_link'" in out.stdout, out.stdout
    out = sojourn("topic", "hz", f"{ns}/scan", "--timeout", "2.5", "--connect", endpoint, timeout=20)
    rates = [float(line.split()[-1]) for line in out.stdout.splitlines() if line.startswith("average rate")]
    assert rates and 15 < rates[-1] < 25, out.stdout

    children = descendants(proc)
    assert len(children) >= 4
    output = stop_launcher(proc)
    assert proc.returncode == 0, output
    assert "summary:" in output and "exit code 0" in output
    for name in ("tf", "scanner", "monitor", "relay"):
        assert f"[{name}]" in output or name in output.split("summary:")[1]
    psutil.wait_procs(children, timeout=5)
    assert not [c for c in children if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]


def test_invalid_messages_are_dropped_counted_and_the_node_lives(graph):
    proc, session, ns, _ = graph
    pub = session.declare_publisher(f"{ns}/scan")
    wait_for(lambda: pub.matching_status.matching, timeout=5, what="subscribers to match")
    wrong = Image.from_array(np.zeros((2, 2), np.uint8), "mono8")
    for payload in (codec.encode(wrong), b"garbage", codec.encode(wrong)[:30]):
        pub.put(payload)
    # The relay's queue (100) keeps them all; the monitor's keep-last-1 may drop some unread.
    wait_for(lambda: node_info(session, ns, "relay")["inputs"]["scan"]["invalid"] == 3, timeout=5,
             what="three invalid messages counted")
    before = node_info(session, ns, "relay")["outputs"]["out"]["published"]
    wait_for(lambda: node_info(session, ns, "relay")["outputs"]["out"]["published"] > before + 5, timeout=5,
             what="the relay to keep working")
    output = stop_launcher(proc)
    assert "dropped invalid message on" in output and f"{ns}/scan" in output
    assert "expected sojourn/LaserScan, got sojourn/Image" in output


def test_crash_is_reported_with_its_status_and_fails_the_run(tmp_path, namespace, port):
    f = run_file(tmp_path, namespace, port, f"""
        plugins:
          - {{name: steady, plugin: fixture_plugins:Logger}}
          - name: crash
            plugin: fixture_plugins:Crasher
            params: {{after_s: 0.5, code: 3}}
          - name: raiser
            plugin: fixture_plugins:Crasher
            params: {{after_s: 0.5, code: -1}}
        """)
    t0 = time.monotonic()
    out = sojourn("launch", str(f), "--for", "3")
    assert out.returncode == 1, out.stdout
    assert "plugin 'crash' exit 3" in out.stdout
    assert "plugin 'raiser' exit 1" in out.stdout and "RuntimeError: deliberate crash" in out.stdout
    assert time.monotonic() - t0 < 15
    summary = out.stdout.split("summary:")[1]
    assert "steady" in summary and "exit 0" in summary and "exit 3" in summary


def test_a_plugin_gets_one_thread_per_library_unless_its_env_says(tmp_path, namespace, port):
    f = run_file(tmp_path, namespace, port, """
        plugins:
          - {name: plain, plugin: fixture_plugins:ThreadReport}
          - name: wide
            plugin: fixture_plugins:ThreadReport
            env: {OMP_NUM_THREADS: "2", OPENCV_FOR_THREADS_NUM: "2"}
        """)
    out = sojourn("launch", str(f), "--for", "4")
    assert out.returncode == 0, out.stdout
    lines = {line.split("]")[0].strip("["): line for line in out.stdout.splitlines() if "threads OMP" in line}
    assert "OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 OPENCV_FOR_THREADS_NUM=1 opencv=1" in lines["plain"], out.stdout
    assert "OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=1 OPENCV_FOR_THREADS_NUM=2 opencv=2" in lines["wide"], out.stdout


def test_plugin_env_the_user_and_the_launch_file_win_over_one_thread():
    from sojourn.core.threads import ONE_THREAD, plugin_env
    env = plugin_env({"OPENBLAS_NUM_THREADS": "4"}, base={"OMP_NUM_THREADS": "3", "HOME": "/h"})
    assert env["OMP_NUM_THREADS"] == "3" and env["OPENBLAS_NUM_THREADS"] == "4" and env["HOME"] == "/h"
    assert all(env[k] == v for k, v in ONE_THREAD.items() if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"))


def test_required_plugin_ends_the_run_and_respawn_restarts(tmp_path, namespace, port):
    f = run_file(tmp_path, namespace, port, f"""
        plugins:
          - {{name: steady, plugin: fixture_plugins:Logger}}
          - name: phoenix
            plugin: fixture_plugins:Crasher
            params: {{after_s: 0.2, code: 2, once_marker: "{tmp_path / 'crashed-once'}"}}
            respawn: true
            respawn_delay_s: 0.1
          - name: boss
            plugin: fixture_plugins:Crasher
            params: {{after_s: 4.0, code: 0}}
            required: true
        """)
    t0 = time.monotonic()
    out = sojourn("launch", str(f), "--for", "30")
    elapsed = time.monotonic() - t0
    assert "required plugin 'boss' exit 0" in out.stdout, out.stdout
    assert elapsed < 20  # ended by boss, not by --for
    assert "respawning phoenix (restart 1)" in out.stdout and "restart 2" not in out.stdout
    assert out.returncode == 0, out.stdout  # the respawned one is not counted as a failure


def test_stubborn_plugin_is_killed_and_reported(tmp_path, namespace, port):
    f = run_file(tmp_path, namespace, port, f"""
        sigint_timeout_s: 0.5
        sigterm_timeout_s: 0.5
        plugins:
          - {{name: mule, plugin: fixture_plugins:Stubborn}}
        """)
    out = sojourn("launch", str(f), "--for", "1")
    assert "sending SIGKILL to mule" in out.stdout
    assert "killed by SIGKILL" in out.stdout and out.returncode == 1


def test_killed_launcher_leaves_no_orphans(tmp_path, namespace, port):
    f = run_file(tmp_path, namespace, port, f"""
        plugins:
          - {{name: a, plugin: fixture_plugins:Logger}}
          - {{name: b, plugin: fixture_plugins:Ticker}}
        """)
    proc = start("launch", str(f))
    children = wait_for(lambda: len(descendants(proc)) >= 2 and descendants(proc), timeout=15, what="children")
    time.sleep(1.0)
    proc.kill()  # SIGKILL: the launcher gets no chance to clean up
    proc.communicate()
    gone, alive = psutil.wait_procs(children, timeout=5)
    assert not alive, alive


def flood_slow_sink(tmp_path, namespace, port, plugin: str, beams: int) -> tuple[dict, int, str]:
    """60 scans at once to a sink taking 50 ms each: its input's counters, a scan's size, the output."""
    f = run_file(tmp_path, namespace, port, f"""
        plugins:
          - {{name: sink, plugin: fixture_plugins:{plugin}, params: {{delay_s: 0.05}}}}
        """)
    proc = start("launch", str(f))
    try:
        session = joined(port, namespace, "sink")
        pub = session.declare_publisher(f"{namespace}/scan")
        wait_for(lambda: pub.matching_status.matching, timeout=5, what="the sink to match")
        scan = LaserScan(angle_min=0, angle_max=1, angle_increment=0.01, range_min=0, range_max=1,
                         ranges=np.ones(beams))
        for _ in range(60):
            pub.put(codec.encode(scan))
        info = wait_for(lambda: (i := node_info(session, namespace, "sink")["inputs"]["scan"])["received"] == 60 and i,
                        timeout=10, what="60 received")
        session.close()
        return info, len(codec.encode(scan)), stop_launcher(proc)
    finally:
        if proc.poll() is None:
            proc.kill()


def test_keep_last_queue_drops_the_oldest_and_counts(tmp_path, namespace, port):
    info, _, out = flood_slow_sink(tmp_path, namespace, port, "SlowSink", 101)
    assert info["dropped"] >= 30  # the handler takes 50 ms, the queue holds 2
    assert "fell behind: dropping the oldest messages" in out


def test_a_byte_bound_queue_drops_by_size_not_count(tmp_path, namespace, port):
    info, size, out = flood_slow_sink(tmp_path, namespace, port, "SlowByteSink", 201)
    # 1000 messages deep, but 60 × 1.2 kB is over the 4 kB bound: all but a few are dropped.
    assert 60 - 4000 // size - 10 <= info["dropped"] < 60, (info, size)
    assert "fell behind: dropping the oldest messages" in out and "0.0 MiB" in out, out


def test_sim_clock_drives_timers_and_stamps(tmp_path, namespace, port):
    f = run_file(tmp_path, namespace, port, f"""
        clock: sim
        plugins:
          - {{name: ticker, plugin: fixture_plugins:Ticker, params: {{period_s: 1.0}}}}
        """)
    proc = start("launch", str(f))
    try:
        session = joined(port, namespace, "ticker")
        ticks = Collector(session, f"{namespace}/tick", PoseStamped)
        clock = session.declare_publisher(f"{namespace}/clock")
        wait_for(lambda: clock.matching_status.matching, timeout=5, what="the ticker to match")
        clock.put(codec.encode(Clock(clock=100 * 10**9)))
        time.sleep(1.5)  # 1.5 s of wall time but no sim time: no tick
        assert len(ticks) == 0
        for i in range(1, 201):  # 20 simulated seconds in about a quarter of a second
            clock.put(codec.encode(Clock(clock=100 * 10**9 + i * 10**8)))
            time.sleep(0.001)
        wait_for(lambda: len(ticks) >= 19, timeout=15, what="19 ticks")
        time.sleep(0.3)
        stamps = [t.header.stamp for t in ticks.items]
        assert 19 <= len(stamps) <= 21
        assert all(100 * 10**9 <= s <= 120 * 10**9 for s in stamps)
        assert np.allclose(np.diff(stamps), 1e9, atol=5e8)  # the clock runs 100× real time here
        session.close()
    finally:
        stop_launcher(proc)


def test_run_alone_reports_bad_params_and_missing_bus(port):
    out = sojourn("run", "synthetic_scan", "--param", "rate_hz=-2", "--param", "beams=lots")
    assert out.returncode == 2
    assert "rate_hz: Input should be greater than 0" in out.stdout and "beams:" in out.stdout
    out = sojourn("run", "synthetic_scan", "--connect", f"tcp/127.0.0.1:{port}")
    assert out.returncode == 3 and "cannot reach the sojourn bus" in out.stdout and "sojourn bus" in out.stdout
    out = sojourn("run", "nope")
    assert out.returncode == 2 and "no plugin 'nope'" in out.stdout


def test_list_plugins_shows_descriptions():
    out = sojourn("list", "plugins")
    assert out.returncode == 0
    lines = {line.split()[0]: line for line in out.stdout.splitlines() if line.strip()}
    assert {"tf", "recorder", "synthetic_scan", "scan_monitor"} <= set(lines)
    assert "Buffers transforms" in lines["tf"]


def test_free_ports_lie_below_the_ephemeral_range_and_do_not_repeat():
    # A port from the kernel's ephemeral range can be taken by another process's outgoing
    # connection before a test's listener binds it; two calls before a bind must not collide.
    import socket
    from pathlib import Path

    from sojourn.core import bus

    lo = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    taken = socket.socket()
    first = bus.free_port()
    taken.bind(("127.0.0.1", first + 1))              # the next in turn is busy: skipped
    try:
        ports = [first] + [bus.free_port() for _ in range(20)]
    finally:
        taken.close()
    assert len(set(ports)) == len(ports) and first + 1 not in ports
    assert all(lo - 12_000 <= p < lo for p in ports), ports


def test_port_zero_and_nothing_listens_beyond_loopback(tmp_path, namespace):
    f = run_file(tmp_path, namespace, 0, f"""
        plugins:
          - {{name: a, plugin: fixture_plugins:Ticker}}
          - {{name: b, plugin: fixture_plugins:Logger}}
        """)
    proc = start("launch", str(f))
    try:
        # Both children connect to the port the router really got, or they would never come up.
        wait_for(lambda: len(descendants(proc)) >= 2, timeout=15, what="children")
        procs = [psutil.Process(proc.pid), *descendants(proc)]

        def listening():
            socks = []
            for p in procs:
                conns = p.net_connections(kind="inet") if hasattr(p, "net_connections") else p.connections(kind="inet")
                socks += [c for c in conns if c.status == psutil.CONN_LISTEN]
            return socks
        socks = wait_for(lambda: len(listening()) >= 3 and listening(), timeout=15, what="router + 2 peers listening")
        assert all(s.laddr.ip == "127.0.0.1" for s in socks), socks
        udp = [c for p in procs for c in (p.net_connections(kind="udp") if hasattr(p, "net_connections") else p.connections(kind="udp"))]
        assert not udp, f"multicast scouting should be off: {udp}"
        out = stop_launcher(proc)
        assert "bus on tcp/127.0.0.1:" in out and ":0," not in out.splitlines()[0]
        assert proc.returncode == 0, out
    finally:
        if proc.poll() is None:
            proc.kill()


def test_record_info_and_replay_from_the_cli(graph, tmp_path):
    proc, session, ns, endpoint = graph
    out_file = tmp_path / "run.mcap"
    out = sojourn("record", "**", "-n", ns, "--for", "2", "-o", str(out_file), "--connect", endpoint)
    assert out.returncode == 0, out.stdout
    info = sojourn("info", str(out_file))
    assert info.returncode == 0
    for key, schema in ((f"{ns}/scan", "foxglove.LaserScan"), (f"{ns}/tf", "foxglove.FrameTransforms"),
                        (f"{ns}/odom", "foxglove.PoseInFrame"), (f"{ns}/tf_static", "foxglove.FrameTransforms")):
        assert f"Topic: {key} " in info.stdout and schema in info.stdout, info.stdout
    # Replayed into another namespace, the scans arrive typed, with the clock driven.
    other = f"{ns}x"
    scans = Collector(session, f"{other}/scan", LaserScan)
    clocks = Collector(session, f"{other}/clock", Clock)
    out = sojourn("replay", str(out_file), "--fast", "--remap-namespace", f"{ns}={other}", "--connect", endpoint)
    assert out.returncode == 0, out.stdout
    wait_for(lambda: len(scans) >= 20, timeout=10, what="replayed scans")
    assert len(clocks) > 0 and all(len(s.ranges) == 180 for s in scans.items)
    assert sojourn("info", str(tmp_path / "missing.mcap")).returncode == 2
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file")
    bad = sojourn("info", str(tmp_path / "junk.mcap"))
    assert bad.returncode == 1 and "error" in bad.stdout and "Traceback" not in bad.stdout


def test_topic_pub_reaches_a_plugin(graph):
    proc, session, ns, endpoint = graph
    relayed = Collector(session, f"{ns}/relayed/scan", LaserScan)
    wait_for(lambda: len(relayed) > 0, timeout=10, what="the relay")
    scan_yaml = "{header: {frame_id: typed}, angle_min: 0, angle_max: 1, angle_increment: 0.5, range_min: 0, range_max: 9, ranges: [1, 2, 3]}"
    out = sojourn("topic", "pub", f"{ns}/scan", "LaserScan", scan_yaml, "-c", "3", "-r", "20", "--connect", endpoint)
    assert out.returncode == 0 and "published 3 sojourn/LaserScan" in out.stdout, out.stdout
    wait_for(lambda: sum(m.header.frame_id == "typed" for m in list(relayed.items)) == 3, timeout=5,
             what="three published scans relayed")
    bad = sojourn("topic", "pub", f"{ns}/scan", "LaserScan", "{ranges: [1]}", "--connect", endpoint)
    assert bad.returncode == 2 and "angle_min" in bad.stdout and "Field required" in bad.stdout


def test_the_node_allocator_tuning_applies_on_glibc_and_can_be_switched_off(monkeypatch):
    import ctypes
    import sys
    from sojourn.core.node import tune_allocator
    glibc = sys.platform.startswith("linux") and hasattr(ctypes.CDLL(None), "gnu_get_libc_version")
    assert tune_allocator() is glibc
    monkeypatch.setenv("SOJOURN_MALLOC_TUNE", "0")
    assert tune_allocator() is False
