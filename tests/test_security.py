"""TLS links with certificates and Zenoh access control, configured from the launch file.

The certificates are made here with the openssl commands of docs/deployment.md: one CA signs
the base station, the rover (both allowed) and an intruder (a valid certificate whose name the
access control does not allow); a second CA signs a forger's.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest
import zenoh

from conftest import Collector, joined, sojourn, start, stop_launcher, write_launch
from sojourn.core import bus, codec
from sojourn.schemas import Header, LaserScan, PoseStamped

ALLOWED = ["base", "rover"]


def make_ca(d: Path, name: str) -> None:
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
                    "-days", "3650", "-subj", f"/CN={name}", "-keyout", d / f"{name}.key", "-out", d / f"{name}.pem"],
                   check=True, capture_output=True)


def make_cert(d: Path, name: str, ca: str) -> None:
    (d / f"{name}.ext").write_text(f"subjectAltName=DNS:{name},DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n"
                                   "keyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\n")
    subprocess.run(["openssl", "req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
                    "-subj", f"/CN={name}", "-keyout", d / f"{name}.key", "-out", d / f"{name}.csr"],
                   check=True, capture_output=True)
    subprocess.run(["openssl", "x509", "-req", "-in", d / f"{name}.csr", "-CA", d / f"{ca}.pem", "-CAkey", d / f"{ca}.key",
                    "-CAcreateserial", "-days", "825", "-out", d / f"{name}.pem", "-extfile", d / f"{name}.ext"],
                   check=True, capture_output=True)


@pytest.fixture(scope="module")
def certs(tmp_path_factory) -> Path:
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed: cannot make the test certificates")
    d = tmp_path_factory.mktemp("certs")
    make_ca(d, "ca")
    make_ca(d, "otherca")
    for name in ("base", "rover", "intruder"):
        make_cert(d, name, "ca")
    make_cert(d, "forger", "otherca")
    return d


def tls_yaml(d: Path, name: str, ca: str = "ca") -> str:
    return (f"{{root_ca_certificate: {d / (ca + '.pem')}, certificate: {d / (name + '.pem')}, "
            f"private_key: {d / (name + '.key')}}}")


ACL = {  # as docs/deployment.md: loopback plugins and our computers may do anything, nobody else anything
    "default_permission": "deny",
    "rules": [{"id": "everything", "permission": "allow", "key_exprs": ["**"],
               "messages": ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                            "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"]}],
    "subjects": [{"id": "local plugins", "link_protocols": ["tcp"]},  # tcp listens on loopback only
                 {"id": "our computers", "cert_common_names": ALLOWED}],
    "policies": [{"rules": ["everything"], "subjects": ["local plugins", "our computers"]}],
}


def tls_client(d: Path, tls_port: int, name: str | None, ca: str = "ca") -> zenoh.Session:
    if name is None:  # no certificate of its own, but it trusts our CA
        extra = {"transport/link/tls/root_ca_certificate": str(d / "ca.pem")}
    else:
        extra = bus.TlsConfig(root_ca_certificate=str(d / f"{ca}.pem"), certificate=str(d / f"{name}.pem"),
                              private_key=str(d / f"{name}.key")).zenoh_entries()
    return zenoh.open(bus.zenoh_config("client", [], [f"tls/localhost:{tls_port}"], extra, connect_timeout_ms=1500))


def scan(seq: int) -> bytes:
    return codec.encode(LaserScan(header=Header(stamp=seq, frame_id="laser"), angle_min=0.0, angle_max=1.0,
                                  angle_increment=0.5, range_min=0.1, range_max=5.0, ranges=[1.0, 2.0, 3.0]))


def test_only_peers_with_the_right_certificate_can_subscribe_or_publish(tmp_path, certs, namespace, port):
    tls_port = bus.free_port()
    f = write_launch(tmp_path, f"""
        namespace: {namespace}
        bus:
          listen: [tcp/127.0.0.1:{port}, tls/localhost:{tls_port}]
          tls: {tls_yaml(certs, "base")}
          access_control: {json.dumps(ACL)}
        plugins:
          - {{name: ticker, plugin: fixture_plugins:Ticker, params: {{period_s: 0.05}}}}
          - {{name: relay, plugin: "fixture_plugins:Relay", remap: {{out: relayed/scan}}}}
        """)
    proc = start("launch", str(f))
    sessions = []
    try:
        local = joined(port, namespace, "ticker", "relay")
        sessions.append(local)
        relayed = Collector(local, f"{namespace}/relayed/scan", LaserScan)
        results = {}
        for who in ("rover", "intruder"):
            s = tls_client(certs, tls_port, who)
            sessions.append(s)
            ticks = Collector(s, f"{namespace}/tick", PoseStamped)
            time.sleep(0.7)  # let the subscription reach the router
            before = len(relayed)
            for i in range(10):
                s.put(f"{namespace}/scan", scan(i))
                time.sleep(0.03)
            time.sleep(0.7)
            infos = [r for r in s.get(f"{namespace}/@node/*", timeout=1.0) if r.ok is not None]
            results[who] = (len(ticks), len(relayed) - before, len(infos))
        assert results["rover"][0] >= 10 and results["rover"][1:] == (10, 2), results  # allowed: both ways
        assert results["intruder"] == (0, 0, 0), results  # a valid certificate, a name not allowed: nothing
        for who, ca in ((None, "ca"), ("forger", "otherca")):
            with pytest.raises(zenoh.ZError, match="Unable to connect"):  # mutual TLS: no handshake at all
                sessions.append(tls_client(certs, tls_port, who, ca))
        out = stop_launcher(proc)
    finally:
        for s in sessions:
            s.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, out
    assert f"tls/localhost:{tls_port}" in out.splitlines()[0]


def test_launcher_drives_an_agent_over_mutual_tls(tmp_path, certs, namespace, port):
    agent_port = bus.free_port()
    (tmp_path / "agent.yaml").write_text(f"name: rover\nbus:\n  listen: [tcp/127.0.0.1:{bus.free_port()}, "
                                         f"tls/localhost:{agent_port}]\n  tls: {tls_yaml(certs, 'rover')}\n"
                                         f"  access_control: {json.dumps(ACL)}\n")
    agent = start("agent", "--config", str(tmp_path / "agent.yaml"))
    f = write_launch(tmp_path, f"""
        namespace: {namespace}
        bus: {{listen: [tcp/127.0.0.1:{port}], tls: {tls_yaml(certs, "base")}}}
        hosts: {{rover: {{connect: [tls/localhost:{agent_port}]}}}}
        plugins:
          - {{name: ticker, plugin: fixture_plugins:Ticker, host: rover}}
        """)
    try:
        out = sojourn("launch", str(f), "--for", "2", timeout=60)
    finally:
        agent_out = stop_launcher(agent)
    assert out.returncode == 0, out.stdout + agent_out
    assert "all plugins up" in out.stdout and "ticker@rover" in out.stdout, out.stdout
    assert re.search(r"ticker@rover\s+fixture_plugins:Ticker\s+exit 0\s+0\s+0\s+[1-9]\d*", out.stdout), out.stdout
