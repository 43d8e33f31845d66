"""Several computers: an agent runs plugins for a launcher elsewhere, over a real network link.

The two-computer test makes two network namespaces joined by a veth pair (root is needed; it is
skipped, with the reason, where they cannot be made), runs an agent in one and the launcher in
the other, and then cuts the link.
"""

from __future__ import annotations

import re
import subprocess
import time
import uuid

import pytest

from conftest import ENV, SOJOURN, Collector, Lines, joined, run_file, sojourn, start, wait_for, write_launch
from sojourn.core import bus
from sojourn.core.recording import read_messages
from sojourn.schemas import LaserScan


def spawn(*cmd: str, netns: str | None = None) -> Lines:
    prefix = ["ip", "netns", "exec", netns] if netns else []
    return Lines(subprocess.Popen([*prefix, *cmd], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, start_new_session=True))


# -- one machine: the agent protocol over loopback ---------------------------------------------

def test_remote_plugin_on_an_agent_with_node_list_hosts_and_kill(tmp_path, namespace, port):
    agent_port = bus.free_port()
    agent = spawn(*SOJOURN, "agent", "--name", "mast", "--listen", f"tcp/127.0.0.1:{agent_port}")
    f = run_file(tmp_path, namespace, port, f"""
        hosts:
          mast: {{connect: [tcp/127.0.0.1:{agent_port}]}}
        plugins:
          - name: scanner
            plugin: synthetic_scan
            params: {{rate_hz: 20, beams: 30, seed: 1}}
            host: mast
          - {{name: relay, plugin: "fixture_plugins:Relay", remap: {{out: relayed/scan}}}}
          - name: crash
            plugin: fixture_plugins:Crasher
            params: {{after_s: 2.0, code: 7}}
            host: mast
          - {{name: talker, plugin: fixture_plugins:Logger, host: mast}}
        """)
    launcher = spawn(*SOJOURN, "launch", str(f))
    try:
        session = joined(port, namespace, "scanner", "relay")  # crash may be gone by then
        relayed = Collector(session, f"{namespace}/relayed/scan", LaserScan)
        wait_for(lambda: len(relayed) >= 5, timeout=10, what="scans relayed from the agent's scanner")
        out = sojourn("node", "list", "--connect", f"tcp/127.0.0.1:{port}", "-n", namespace).stdout
        rows = {line.split()[0]: line for line in out.splitlines() if line.startswith(namespace)}
        assert re.search(r"\bmast:\d+", rows[f"{namespace}/scanner"]), out
        assert "mast:" not in rows[f"{namespace}/relay"], out
        wait_for(lambda: "plugin 'crash' on host 'mast' exit 7" in launcher.text(), timeout=10, what="the remote exit")
        session.close()
    finally:
        text = launcher.stop()
        agent_text = agent.stop()
    assert launcher.proc.returncode == 1, text  # the crash fails the run
    assert re.search(r"scanner@mast\s+synthetic_scan\s+exit 0", text), text
    assert re.search(r"\[talker@mast\] INFO tick \d+", text), text  # a remote plugin's output reaches the launcher
    assert f"{namespace}/scanner exit 0" in agent_text, agent_text


def test_unknown_and_unreachable_hosts_are_clear_errors(tmp_path, namespace, port):
    f = run_file(tmp_path, namespace, port, """
        plugins:
          - {name: scanner, plugin: synthetic_scan, host: mast}
        """)
    out = sojourn("launch", str(f), "--check")
    assert out.returncode == 2
    assert re.search(r"launch\.yaml:4:\d+: plugins\[0\]\.host: unknown host 'mast'; hosts: none declared", out.stdout), out.stdout

    nobody = bus.free_port()
    f = run_file(tmp_path, namespace, port, f"""
        hosts:
          mast: {{connect: [tcp/127.0.0.1:{nobody}], timeout_s: 1.5}}
        plugins:
          - {{name: scanner, plugin: synthetic_scan, host: mast}}
          - {{name: local, plugin: fixture_plugins:Logger}}
        """)
    t0 = time.monotonic()
    out = sojourn("launch", str(f), "--for", "5")
    assert out.returncode == 2, out.stdout
    assert (f"host 'mast' (plugins scanner): no agent answered on @sojourn/agent/mast within 1.5 s; "
            f"run `sojourn agent --name mast` there and check that it listens on tcp/127.0.0.1:{nobody}") in out.stdout
    assert re.search(r"local\s+fixture_plugins:Logger\s+not started", out.stdout), out.stdout
    assert time.monotonic() - t0 < 10


def test_agent_stops_the_plugins_of_a_launcher_that_died(tmp_path, namespace, port):
    # This time the agent connects to the launcher (it retries until the launcher is up).
    agent = spawn(*SOJOURN, "agent", "--name", "mast", "--listen", f"tcp/127.0.0.1:{bus.free_port()}",
                  "--connect", f"tcp/127.0.0.1:{port}", "--orphan-timeout", "1")
    f = write_launch(tmp_path, f"""
        namespace: {namespace}
        bus: {{listen: [tcp/127.0.0.1:{port}], lease_s: 0.5}}
        hosts: {{mast: {{}}}}
        plugins:
          - {{name: ticker, plugin: fixture_plugins:Ticker, host: mast}}
        """)
    try:
        launcher = start("launch", str(f))
        wait_for(lambda: f"{namespace}/ticker" in agent.text(), timeout=15, what="the agent starting ticker")
        launcher.kill()  # SIGKILL: it cannot tell the agent anything
        launcher.communicate()
        # (on a slow machine it may still be starting: then SIGINT ends it before its handlers are in)
        wait_for(lambda: re.search(rf"{namespace}/ticker (exit|killed by)", agent.text()), timeout=10,
                 what="the agent stopping the orphan")
        assert f"the launcher of {namespace!r} has been unreachable for 1 s" in agent.text()
    finally:
        agent.stop()


# -- two computers: network namespaces and a veth pair -------------------------------------------

def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


@pytest.fixture
def two_hosts():
    """Namespaces ``rover`` (10.77.0.1) and ``base`` (10.77.0.2), one veth link between them."""
    tag = uuid.uuid4().hex[:6]
    rover, base, link = f"sj{tag}r", f"sj{tag}b", f"sj{tag}"
    made = []
    try:
        for ns in (rover, base):
            r = _ip("netns", "add", ns)
            if r.returncode != 0:
                pytest.skip(f"cannot make network namespaces here (`ip netns add` says: {r.stderr.strip()})")
            made.append(ns)
        steps = [("link", "add", f"{link}r", "type", "veth", "peer", "name", f"{link}b"),
                 ("link", "set", f"{link}r", "netns", rover), ("link", "set", f"{link}b", "netns", base),
                 ("-n", rover, "addr", "add", "10.77.0.1/24", "dev", f"{link}r"),
                 ("-n", base, "addr", "add", "10.77.0.2/24", "dev", f"{link}b"),
                 ("-n", rover, "link", "set", "lo", "up"), ("-n", base, "link", "set", "lo", "up"),
                 ("-n", rover, "link", "set", f"{link}r", "up"), ("-n", base, "link", "set", f"{link}b", "up")]
        for step in steps:
            r = _ip(*step)
            if r.returncode != 0:
                pytest.skip(f"cannot set up the veth link (`ip {' '.join(step)}` says: {r.stderr.strip()})")
        yield {"rover": rover, "base": base, "rover_if": f"{link}r"}
    finally:
        for ns in made:
            _ip("netns", "delete", ns)  # takes its end of the veth pair, and so the pair, with it


def test_two_computers_messages_flow_a_cut_link_is_reported_and_traffic_resumes(tmp_path, two_hosts, namespace):
    rover, base = two_hosts["rover"], two_hosts["base"]
    (tmp_path / "agent.yaml").write_text("name: rover\n"
                                         "bus: {listen: [tcp/10.77.0.1:7447, tcp/127.0.0.1:7447], lease_s: 1}\n")
    agent = spawn(*SOJOURN, "agent", "--config", str(tmp_path / "agent.yaml"), netns=rover)
    f = write_launch(tmp_path, f"""
        name: two
        namespace: {namespace}
        bus: {{listen: [tcp/127.0.0.1:7447], lease_s: 1}}
        hosts:
          rover: {{connect: [tcp/10.77.0.1:7447]}}
        plugins:
          - {{name: tf, plugin: tf, host: rover}}
          - name: scanner
            plugin: synthetic_scan
            params: {{rate_hz: 20, beams: 30, seed: 2}}
            host: rover
          - {{name: relay, plugin: "fixture_plugins:Relay", remap: {{out: relayed/scan}}}}
          - {{name: monitor, plugin: scan_monitor}}
          - {{name: recorder, plugin: recorder, params: {{output: "{tmp_path / 'base.mcap'}", topics: [scan], flush_period_s: 0.2}}}}
        """)
    launcher = spawn(*SOJOURN, "launch", str(f), netns=base)
    echo = None
    try:
        wait_for(lambda: "all plugins up" in launcher.text() or launcher.proc.poll() is not None, timeout=45,
                 what="the launcher's plugins up")
        assert "all plugins up" in launcher.text(), launcher.text()
        nodes = subprocess.run(["ip", "netns", "exec", base, *SOJOURN, "node", "list", "-n", namespace],
                               env=ENV, capture_output=True, text=True, timeout=20).stdout
        assert re.search(rf"{namespace}/scanner\s+synthetic_scan\s+rover:\d+", nodes), nodes
        echo = spawn(*SOJOURN, "topic", "echo", f"{namespace}/relayed/scan", netns=base)
        arrived = lambda t0: len(echo.since(t0, r"^--- .*relayed/scan"))  # noqa: E731
        t_start = time.monotonic()
        wait_for(lambda: arrived(t_start) >= 10, timeout=10, what="scans from the rover, relayed on the base")

        t_cut, wall_cut = time.monotonic(), time.time_ns()
        assert _ip("-n", rover, "link", "set", two_hosts["rover_if"], "down").returncode == 0
        wait_for(lambda: launcher.since(t_cut, r"host 'rover' lost .*plugins out of reach: tf, scanner"),
                 timeout=5, what="the launcher reporting the lost host")
        t_lost = launcher.since(t_cut, "host 'rover' lost")[0]
        time.sleep(max(0.0, t_cut + 4.0 - time.monotonic()))
        during = arrived(t_cut + 1.0)  # what was in flight when the link went may still land
        t_up, wall_up = time.monotonic(), time.time_ns()
        assert _ip("-n", rover, "link", "set", two_hosts["rover_if"], "up").returncode == 0
        wait_for(lambda: arrived(t_up) >= 10, timeout=15, what="scans flowing again after the link came back")
        t_resumed = echo.since(t_up, r"^--- ")[9]
        wait_for(lambda: launcher.since(t_up, "host 'rover' is back"), timeout=5, what="the host back")
        assert during == 0, f"{during} scans arrived while the link was down"
        assert t_lost - t_cut < 3.0  # lease 1 s
        print(f"\nlost host reported {t_lost - t_cut:.2f} s after the cut; 10 scans again "
              f"{t_resumed - t_up:.2f} s after the link came back")
        assert launcher.proc.poll() is None and agent.proc.poll() is None  # nothing crashed
    finally:
        if echo is not None:
            echo.stop()
        text = launcher.stop()
        agent_text = agent.stop()
    assert launcher.proc.returncode == 0, text
    assert "Traceback" not in text + agent_text, text + agent_text
    for name in ("tf@rover", "scanner@rover", "relay", "monitor", "recorder"):
        assert re.search(rf"\n\[launch\]\s+{name}\s+\S+\s+exit 0", text), (name, text)
    # The base's recording: the rover's scans before and after the cut, in order.
    stamps = [m.header.stamp for *_, m in read_messages(tmp_path / "base.mcap")]
    assert stamps == sorted(stamps)
    before, after = sum(t < wall_cut for t in stamps), sum(t > wall_up for t in stamps)
    cut = sum(wall_cut <= t <= wall_up for t in stamps)
    assert before >= 10 and after >= 10, (before, after)
    print(f"recorded on the base: {before} scans before the cut, {cut} stamped during the "
          f"{(wall_up - wall_cut) / 1e9:.1f} s cut (of {(wall_up - wall_cut) / 1e9 * 20:.0f} sent), {after} after")
