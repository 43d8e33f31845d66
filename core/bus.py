"""Zenoh sessions and key names.

Topology: the launcher (or ``sojourn bus``) opens a Zenoh *router* that listens on one loopback
endpoint; every plugin is a Zenoh *peer* that connects to it and also listens on an ephemeral
loopback port, so plugins exchange data over direct links instead of through the router
(measured: about 1.5× lower round-trip latency for small messages). Multicast scouting is
off, so nothing is discovered or bound beyond loopback unless a launch file asks for it.

Keys: every key lives under the run's namespace. ``resolve_key("rover", "scan")`` is
``"rover/scan"``; a key with a leading ``/`` is absolute and skips the namespace. Internal keys
(node tokens, TF statics) use ``@``-chunks, which wildcards such as ``rover/**`` never match,
so tools and recorders do not see them.
"""

from __future__ import annotations

import json
import os
import re
import socket
import time
from typing import Any, Literal

import zenoh
from pydantic import BaseModel, ConfigDict, Field

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_NAMESPACE = "sojourn"
ENV_ENDPOINT = "SOJOURN_BUS"  # where `sojourn run`, `topic`, ... connect when not told
ENV_NAMESPACE = "SOJOURN_NAMESPACE"
ENV_HOST = "SOJOURN_HOST"  # the computer's name in the launch file (set by agents and the launcher)
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_\-.]*$")


class BusError(RuntimeError):
    """The bus cannot be reached or configured."""


class TlsConfig(BaseModel):
    """Certificates for ``tls/HOST:PORT`` endpoints (see docs/deployment.md for making them)."""

    model_config = ConfigDict(extra="forbid")
    root_ca_certificate: str = Field(description="CA certificate (PEM file) that signed every computer's certificate")
    certificate: str = Field(description="this computer's certificate (PEM), shown both when listening and when connecting")
    private_key: str = Field(description="this computer's private key (PEM)")
    mutual: bool = Field(True, description="require a certificate signed by the CA from whoever connects (mTLS)")
    verify_name_on_connect: bool = Field(True, description="check that a server's certificate names the host connected to")

    def zenoh_entries(self) -> dict[str, Any]:
        base = "transport/link/tls/"
        return {base + "root_ca_certificate": self.root_ca_certificate,
                base + "listen_certificate": self.certificate, base + "listen_private_key": self.private_key,
                base + "connect_certificate": self.certificate, base + "connect_private_key": self.private_key,
                base + "enable_mtls": self.mutual, base + "verify_name_on_connect": self.verify_name_on_connect}


class BusConfig(BaseModel):
    """How a process joins the Zenoh network."""

    model_config = ConfigDict(extra="forbid")
    mode: Literal["peer", "client", "router"] = Field("router", description="Zenoh mode of the launcher's session")
    listen: list[str] = Field(default_factory=lambda: [DEFAULT_ENDPOINT],
                              description="endpoints the launcher listens on; port 0 picks a free port")
    connect: list[str] = Field(default_factory=list, description="other routers to join (other computers)")
    lease_s: float = Field(3.0, gt=0, description="a link that is silent this long is closed: how fast a lost "
                           "computer is noticed (Zenoh's default is 10 s)")
    tls: TlsConfig | None = Field(None, description="certificates for tls/ endpoints")
    access_control: dict[str, Any] | None = Field(None, description="Zenoh access control (rules, subjects, policies), "
                                                  "as Zenoh's `access_control` config section")
    zenoh: dict[str, Any] = Field(default_factory=dict,
                                  description="raw Zenoh config entries by path, e.g. {'transport/link/tx/batch_size': 8192}")

    def zenoh_entries(self) -> dict[str, Any]:
        """Every Zenoh config entry this adds beyond mode and endpoints, by path."""
        lease_ms = int(self.lease_s * 1000)
        entries: dict[str, Any] = {"transport/link/tx/lease": lease_ms, "transport/link/tx/keep_alive": 4}
        if self.tls is not None:
            entries.update(self.tls.zenoh_entries())
        if self.access_control is not None:
            entries["access_control"] = with_internal_keys({"enabled": True, **self.access_control})
        return {**entries, **self.zenoh}


# sojourn's own keys use @-chunks (node info and tokens, TF statics, ...), which a Zenoh `**` never
# matches; so that a rule on `**` or `rover/**` means what it says, it also gets these below it.
INTERNAL_CHUNKS = ["@node/**", "@launcher", "@tf/**", "@tf_static/**", "@lockstep/**"]


def with_internal_keys(acl: dict[str, Any]) -> dict[str, Any]:
    """An `access_control` section whose rules on ``P/**`` also cover sojourn's internal keys under P."""
    rules = []
    for rule in acl.get("rules", []):
        keys = list(rule.get("key_exprs", []))
        for k in list(keys):
            if k == "**" or k.endswith("/**"):
                keys += [f"{k}/{chunk}" for chunk in INTERNAL_CHUNKS]
                if k == "**":
                    keys.append(f"{AGENT_ROOT}/**")
        rules.append({**rule, "key_exprs": list(dict.fromkeys(keys))} if isinstance(rule, dict) else rule)
    return {**acl, "rules": rules} if "rules" in acl else acl


def zenoh_config(mode: str, listen: list[str], connect: list[str], extra: dict[str, Any] | None = None,
                 connect_timeout_ms: int = 5000) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("adminspace/enabled", "true")  # lets the launcher read its bound port
    if connect and mode != "router":
        conf.insert_json5("connect/timeout_ms", str(connect_timeout_ms))
        conf.insert_json5("connect/exit_on_failure", "true")
    for path, value in (extra or {}).items():
        conf.insert_json5(path, json.dumps(value))
    return conf


def open_peer(endpoint: str | None = None, extra: dict[str, Any] | None = None) -> zenoh.Session:
    """A plugin's session: a peer connected to the run's router, with direct links to the other
    peers. Returns once those links have settled, so that a query made right away (a TF
    listener catching up, say) reaches every peer that is already up."""
    session = _open("peer", ["tcp/127.0.0.1:0"], endpoint, extra)
    t0 = last_change = time.monotonic()
    count = -1
    while time.monotonic() - t0 < 2.0 and time.monotonic() - last_change < 0.1:
        n = len(list(session.info.peers_zid()))
        if n != count:
            count, last_change = n, time.monotonic()
        time.sleep(0.005)
    return session


def open_client(endpoint: str | None = None, extra: dict[str, Any] | None = None) -> zenoh.Session:
    """A tool's session (topic, node, tf, record, replay): a client of the router, which sees
    everything the router sees from the first moment, with no peer links to wait for."""
    return _open("client", [], endpoint, extra)


def _open(mode: str, listen: list[str], endpoint: str | None, extra: dict[str, Any] | None) -> zenoh.Session:
    endpoint = endpoint or os.environ.get(ENV_ENDPOINT, DEFAULT_ENDPOINT)
    try:
        return zenoh.open(zenoh_config(mode, listen, [endpoint], extra))
    except zenoh.ZError as e:
        raise BusError(f"cannot reach the sojourn bus at {endpoint} ({e}); start one with "
                       f"`sojourn launch FILE` or `sojourn bus`, or point {ENV_ENDPOINT} at it") from None


def open_router(cfg: BusConfig) -> tuple[zenoh.Session, list[str]]:
    """The launcher's session, and the endpoints it actually listens on (port 0 resolved)."""
    try:
        session = zenoh.open(zenoh_config(cfg.mode, cfg.listen, cfg.connect, cfg.zenoh_entries()))
    except zenoh.ZError as e:
        raise BusError(f"cannot open the bus on {cfg.listen}: {e}") from None
    return session, bound_endpoints(session) or list(cfg.listen)


def bound_endpoints(session: zenoh.Session) -> list[str]:
    zid = str(session.info.zid())
    for what in ("router", "peer"):
        for reply in session.get(f"@/{zid}/{what}", timeout=2.0):
            if reply.ok is not None:
                try:
                    return list(json.loads(reply.ok.payload.to_string()).get("locators", []))
                except (ValueError, UnicodeDecodeError):
                    pass
    return []


def resolve_key(namespace: str, key: str) -> str:
    if key.startswith("/"):
        resolved = key[1:]
    else:
        resolved = f"{namespace}/{key}" if namespace else key
    try:
        zenoh.KeyExpr(resolved)
    except zenoh.ZError as e:
        raise ValueError(f"invalid key {resolved!r}: {e}") from None
    return resolved


def check_name(name: str, what: str = "name") -> str:
    if not _NAME.match(name):
        raise ValueError(f"invalid {what} {name!r}: use letters, digits, '_', '-' and '.'")
    return name


def node_token_key(namespace: str, node: str) -> str:
    return f"{namespace}/@node/{node}"


AGENT_ROOT = "@sojourn/agent"  # agents serve every namespace, so their keys are outside all of them


def agent_key(host: str, what: str = "") -> str:
    return f"{AGENT_ROOT}/{host}" + (f"/{what}" if what else "")


def launcher_token_key(namespace: str) -> str:
    return f"{namespace}/@launcher"


def host_name() -> str:
    """This computer's name as the launch file knows it."""
    return os.environ.get(ENV_HOST) or socket.gethostname()


def free_port() -> int:
    """A currently free loopback TCP port (for tests and benches that run side by side), below the
    kernel's ephemeral range. A port the kernel hands out for port 0 comes from that range, and
    between its release here and a listener binding it, another process's outgoing connection can
    take it as its local end, and the listener cannot bind (one way a test's agent never comes up,
    as one did once in a full test run).
    Ports are tried in turn from an offset set by the process id, never the same one twice in a
    process, so two calls before either port is bound do not collide either."""
    global _next_port
    lo, hi = _PORTS
    for _ in range(hi - lo):
        port, _next_port = _next_port, lo + (_next_port + 1 - lo) % (hi - lo)
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise OSError(f"no free loopback port in {lo}–{hi - 1}")


def _port_range() -> tuple[int, int]:
    """[lo, hi): the 12 000 ports below the kernel's ephemeral range (Linux's default 32768–60999)."""
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            first = int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        first = 32768
    return max(1024, first - 12_000), first


_PORTS = _port_range()
_next_port = _PORTS[0] + (os.getpid() * 7919) % (_PORTS[1] - _PORTS[0])
