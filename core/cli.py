"""The `sojourn` command: run, launch, inspect, record and replay."""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

from sojourn.core import bus
from sojourn.core.signals import Flag, stop_on_signals

# Heavy modules are imported inside the commands so that `sojourn --help` stays instant.


def _bus_args(p: argparse.ArgumentParser, namespace: bool = True) -> None:
    p.add_argument("--connect", default=None, metavar="ENDPOINT",
                   help=f"bus to join (default ${bus.ENV_ENDPOINT} or {bus.DEFAULT_ENDPOINT})")
    if namespace:
        p.add_argument("-n", "--namespace", default=os.environ.get(bus.ENV_NAMESPACE, bus.DEFAULT_NAMESPACE),
                       help=f"namespace of the run (default ${bus.ENV_NAMESPACE} or {bus.DEFAULT_NAMESPACE!r})")


def _fail(msg: str, code: int = 2) -> int:
    print(f"sojourn: error: {msg}", file=sys.stderr)
    return code


# -- plugins ---------------------------------------------------------------------------------

def cmd_run(a: argparse.Namespace) -> int:
    from sojourn.core import registry
    from sojourn.core.node import NodeRuntime
    from sojourn.core.params import apply_assignments, validate_params
    try:
        cls = registry.load(a.plugin)
        values = apply_assignments(json.loads(a.params_json), a.param)
        params = validate_params(cls.Params, values, where=f"{a.plugin} param ")
        remap = json.loads(a.remap_json)
        apply_assignments(remap, a.remap)
        rt = NodeRuntime(cls, a.name or a.plugin.replace(":", "_").split(".")[-1], params,
                         namespace=a.namespace, remap=remap, endpoint=a.connect, clock=a.clock, plugin_id=a.plugin)
    except (registry.PluginNotFound, ValueError, ImportError) as e:
        return _fail(str(e))
    return rt.run()


def cmd_foxglove(a: argparse.Namespace) -> int:
    params = {"host": a.host, "port": a.port, "encoding": a.encoding, **({"topics": a.topics} if a.topics else {}),
              **({"robot_model": a.urdf} if a.urdf else {})}
    return cmd_run(argparse.Namespace(plugin="foxglove_bridge", param=[], remap=[], params_json=json.dumps(params),
                                      remap_json="{}", name="foxglove", namespace=a.namespace, connect=a.connect,
                                      clock=a.clock))


def cmd_launch(a: argparse.Namespace) -> int:
    from sojourn.core.launch import LaunchError, load_launch
    from sojourn.core.launcher import Launcher
    from sojourn.core.params import apply_assignments
    try:
        launch = load_launch(a.file, args=apply_assignments({}, a.arg), overrides=a.set)
    except LaunchError as e:
        return _fail(f"invalid launch file\n{e}")
    if a.check:
        print(f"{a.file}: ok, {len(launch.spec.plugins)} plugins: {', '.join(p.name for p in launch.spec.plugins)}")
        return 0
    return Launcher(launch, duration_s=a.for_s).run()


def cmd_agent(a: argparse.Namespace) -> int:
    from pydantic import ValidationError
    from sojourn.core.agent import Agent, AgentConfig
    from sojourn.core.config import ConfigError, load_model
    try:
        cfg = load_model(a.config, AgentConfig, "agent config") if a.config else None
        fields = cfg.model_dump() if cfg else {}
        if a.name:
            fields["name"] = a.name
        if a.listen or a.connect:
            fields["bus"] = {**fields.get("bus", {}), **({"listen": a.listen} if a.listen else {}),
                             **({"connect": a.connect} if a.connect else {})}
        if a.orphan_timeout is not None:
            fields["orphan_timeout_s"] = a.orphan_timeout
        fields.setdefault("name", bus.host_name())
        cfg = AgentConfig.model_validate(fields)
    except (ConfigError, ValidationError, ValueError) as e:
        return _fail(f"invalid agent config: {e}")
    return Agent(cfg).run()


def cmd_bus(a: argparse.Namespace) -> int:
    session, endpoints = bus.open_router(bus.BusConfig(listen=a.listen or [bus.DEFAULT_ENDPOINT]))
    print(f"sojourn bus listening on {', '.join(endpoints)}; Ctrl-C to stop", flush=True)
    stop = Flag()
    stop_on_signals(stop)
    stop.wait()
    session.close()
    return 0


def cmd_list(a: argparse.Namespace) -> int:
    from sojourn.core import registry
    if a.what == "plugins":
        rows = []
        for pid, target in registry.available().items():
            try:
                rows.append((pid, registry.load(pid).description()))
            except Exception as e:  # a broken third-party plugin must not hide the others
                rows.append((pid, f"(cannot load {target}: {e})"))
        _table(rows)
    else:
        from sojourn.core.message import message_types
        _table([(name, (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else "")
                for name, cls in message_types().items()])
    return 0


def _table(rows: list[tuple[str, ...]], header: tuple[str, ...] | None = None) -> None:
    rows = ([header] if header else []) + rows
    if not rows:
        return
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(rows[0]) - 1)]
    for r in rows:
        print("  ".join(str(v).ljust(w) for v, w in zip(r, widths)) + ("  " if widths else "") + str(r[-1]))


# -- introspection ---------------------------------------------------------------------------

def _nodes(session, namespace: str | None) -> list[dict]:
    selector = f"{namespace}/@node/*" if namespace else "**/@node/*"
    out = []
    import zenoh
    for reply in session.get(selector, target=zenoh.QueryTarget.ALL, timeout=2.0):
        if reply.ok is not None:
            try:
                out.append(json.loads(reply.ok.payload.to_string()))
            except ValueError:
                pass
    return sorted(out, key=lambda n: (n["namespace"], n["name"]))


def cmd_node(a: argparse.Namespace) -> int:
    with _session(a) as s:
        nodes = _nodes(s, a.namespace if a.namespace_given else None)
    if a.action == "info":
        return _node_info(a.name, nodes)
    if not nodes:
        print("no nodes up")
        return 0
    _table([(f"{n['namespace']}/{n['name']}", n["plugin"], f"{n['host']}:{n['pid']}",
             f"in: {', '.join(i['key'] for i in n['inputs'].values()) or '-'}  "
             f"out: {', '.join(o['key'] for o in n['outputs'].values()) or '-'}") for n in nodes],
           header=("node", "plugin", "host:pid", "wiring"))
    return 0


def _node_info(name: str | None, nodes: list[dict]) -> int:
    """Like `rosnode info`: what one node is, its wiring with message counts, timers and params."""
    if not name:
        return _fail("node info needs a NAME (or NAMESPACE/NAME)")
    found = [n for n in nodes if name in (n["name"], f"{n['namespace']}/{n['name']}")]
    if len(found) != 1:
        up = ", ".join(f"{n['namespace']}/{n['name']}" for n in nodes) or "none"
        what = "no node" if not found else "more than one node (give NAMESPACE/NAME)"
        return _fail(f"{what} named {name!r}; up: {up}", 1)
    n = found[0]
    import yaml
    up_s = (time.time_ns() - n["started_ns"]) * 1e-9 if n.get("started_ns") else None
    print(f"node: {n['namespace']}/{n['name']}\nplugin: {n['plugin']}\nhost: {n['host']}  pid: {n['pid']}"
          + (f"  up: {up_s:.0f} s" if up_s is not None else "") + f"\nclock: {n['clock']}")
    print("inputs:")
    _table([(f"  {port}", i["key"], i["type"], f"received {i['received']}", f"dropped {i['dropped']}",
             f"invalid {i['invalid']}", f"queue {i.get('queue', '?')}") for port, i in n["inputs"].items()]
           or [("  -",)])
    print("outputs:")
    _table([(f"  {port}", o["key"], o["type"], f"published {o['published']}") for port, o in n["outputs"].items()]
           or [("  -",)])
    if n.get("timers"):
        print("timers: " + ", ".join(f"every {t:g} s" for t in n["timers"]))
    if n.get("params"):
        print("params:\n" + "".join(f"  {line}\n" for line in
                                     yaml.safe_dump(n["params"], sort_keys=False).splitlines()), end="")
    return 0


def cmd_topic(a: argparse.Namespace) -> int:
    if a.action == "list":
        with _session(a) as s:
            nodes = _nodes(s, a.namespace if a.namespace_given else None)
        topics: dict[str, dict] = {}
        for n in nodes:
            for io, role in (("outputs", "pub"), ("inputs", "sub")):
                for port in n[io].values():
                    t = topics.setdefault(port["key"], {"type": port["type"], "pub": [], "sub": []})
                    if t["type"] == "*":
                        t["type"] = port["type"]
                    t[role].append(n["name"])
        _table([(k, t["type"], f"{len(t['pub'])} pub, {len(t['sub'])} sub") for k, t in sorted(topics.items())],
               header=("key", "type", "endpoints") if topics else None)
        if not topics:
            print("no topics (no nodes up)")
        return 0
    if a.key is None:
        return _fail(f"topic {a.action} needs a KEY")
    return {"echo": _echo, "hz": _hz, "pub": _pub}[a.action](a)


def _pub(a: argparse.Namespace) -> int:
    """Like `rostopic pub`: a message given as YAML, once or at a rate."""
    import yaml
    from pydantic import ValidationError
    from sojourn.core import codec
    from sojourn.core.message import message_type
    from sojourn.core.params import format_validation_error
    if a.type is None:
        return _fail("usage: sojourn topic pub KEY TYPE [YAML] [--rate HZ] [--count N]")
    try:
        cls = message_type(a.type if "/" in a.type else f"sojourn/{a.type}")
        fields = yaml.safe_load(a.yaml or "{}") or {}
        msg = cls.model_validate(fields)
    except KeyError as e:
        return _fail(str(e.args[0]))
    except yaml.YAMLError as e:
        return _fail(f"bad YAML: {e}")
    except ValidationError as e:
        return _fail(f"bad {a.type}:\n{format_validation_error(e)}")
    stop = Flag()
    stop_on_signals(stop)
    count = a.count or (0 if a.rate else 1)
    with _session(a) as session:
        pub = session.declare_publisher(a.key)
        deadline = time.monotonic() + 2.0  # like rostopic: give subscribers a moment to match
        while not pub.matching_status.matching and time.monotonic() < deadline and not stop.is_set():
            time.sleep(0.01)
        sent = 0
        while not stop.is_set() and (count == 0 or sent < count):
            pub.put(codec.encode(msg))
            sent += 1
            if a.rate and (count == 0 or sent < count):
                stop.wait(1.0 / a.rate)
        time.sleep(0.1)  # let the last one leave before the session closes
    print(f"published {sent} {cls.__type_name__} on {a.key}")
    return 0


def _echo(a: argparse.Namespace) -> int:
    from sojourn.core import codec
    import numpy as np
    done, count = Flag(), [0]
    lock = threading.Lock()

    def on_sample(sample) -> None:
        try:
            msg = codec.decode(sample.payload.to_bytes())
            kind, text = msg.__type_name__, _format_msg(msg.model_dump(), np, full=a.full)
        except codec.DecodeError as e:
            kind, text = "?", f"<invalid message: {e}>"
        with lock:
            if done.is_set():
                return
            print(f"--- {sample.key_expr}  [{kind}]\n{text}", flush=True)
            count[0] += 1
            if a.count and count[0] >= a.count:
                done.set()
    return _subscribe_until(a, on_sample, done)


def _format_msg(value, np, full: bool, indent: str = "") -> str:
    if isinstance(value, dict):
        lines = []
        for k, v in value.items():
            if isinstance(v, dict) and v:
                lines.append(f"{indent}{k}:\n{_format_msg(v, np, full, indent + '  ')}")
            else:
                lines.append(f"{indent}{k}: {_format_msg(v, np, full, indent + '  ')}")
        return "\n".join(lines)
    if isinstance(value, np.ndarray):
        if full or value.size <= 12:
            return np.array2string(value, threshold=sys.maxsize if full else 1000, separator=", ").replace("\n", " ")
        return f"<{value.dtype} array {'×'.join(map(str, value.shape))}: {np.array2string(value.ravel()[:6], separator=', ')[:-1]}, ...]>"
    if isinstance(value, list) and value and isinstance(value[0], dict):
        return "\n" + "\n".join(f"{indent}- " + _format_msg(v, np, full, indent + "  ").lstrip() for v in value)
    return repr(value) if isinstance(value, str) else str(value)


def _hz(a: argparse.Namespace) -> int:
    stamps: list[float] = []
    lock = threading.Lock()

    def on_sample(_sample) -> None:
        with lock:
            stamps.append(time.monotonic())
            del stamps[:-a.window]

    done = Flag()

    def report() -> None:
        while not done.wait(1.0):
            with lock:
                s = list(stamps)
            if len(s) < 2:
                print("no new messages" if not s else "1 message so far", flush=True)
                continue
            import statistics
            d = [b - x for x, b in zip(s, s[1:])]
            mean = statistics.fmean(d)
            print(f"average rate: {1 / mean:.3f}\n\tmin: {min(d):.3f}s max: {max(d):.3f}s "
                  f"std dev: {statistics.pstdev(d):.5f}s window: {len(s)}", flush=True)
    threading.Thread(target=report, daemon=True).start()
    return _subscribe_until(a, on_sample, done)


def _subscribe_until(a: argparse.Namespace, on_sample, done: Flag) -> int:
    stop_on_signals(done)
    with _session(a) as session:
        sub = session.declare_subscriber(a.key, on_sample)
        done.wait(a.timeout if a.timeout else None)
        done.set()
        sub.undeclare()
    return 0


class _session:
    """A tool's peer session as a context manager, with a clean error when no bus is up."""

    def __init__(self, a: argparse.Namespace):
        self.endpoint = a.connect

    def __enter__(self):
        try:
            self.s = bus.open_client(self.endpoint)
        except bus.BusError as e:
            print(f"sojourn: error: {e}", file=sys.stderr)
            raise SystemExit(3)
        return self.s

    def __exit__(self, *exc) -> None:
        self.s.close()


def cmd_tf(a: argparse.Namespace) -> int:
    from sojourn.core import codec
    from sojourn.core.tf import LOOKUP_KEY, TREE_KEY
    with _session(a) as s:
        if a.action == "tree":
            replies = [r for r in s.get(f"{a.namespace}/{TREE_KEY}", timeout=2.0)]
            ok = [r.ok for r in replies if r.ok is not None]
            if not ok:
                return _fail(f"no TF service answers on {a.namespace}/{TREE_KEY} (is a `tf` plugin running?)", 1)
            text = json.loads(ok[0].payload.to_string())["text"]
            print(text or "(no frames yet)")
            return 0
        if not (a.target and a.source):
            return _fail("usage: sojourn tf lookup TARGET SOURCE [--time NS]")
        selector = f"{a.namespace}/{LOOKUP_KEY}?target={a.target};source={a.source};time={a.time}"
        for r in s.get(selector, timeout=2.0):
            if r.ok is not None:
                ts = codec.decode(r.ok.payload.to_bytes())
                t, q = ts.transform.translation, ts.transform.rotation
                print(f"{a.target} <- {a.source} at {ts.header.stamp / 1e9:.6f} s\n"
                      f"  translation: [{t.x:.6f}, {t.y:.6f}, {t.z:.6f}]\n"
                      f"  rotation (xyzw): [{q.x:.6f}, {q.y:.6f}, {q.z:.6f}, {q.w:.6f}]  yaw {q.yaw():.6f} rad")
                return 0
            return _fail(r.err.payload.to_string(), 1)
        return _fail("no TF service answered (is a `tf` plugin running?)", 1)


# -- recordings ------------------------------------------------------------------------------

def _encoding_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--encoding", choices=["protobuf", "json"], default="protobuf",
                   help="how the types with a Foxglove schema are written (default protobuf: arrays as raw bytes)")
    p.add_argument("--compression", choices=["lz4", "zstd", "none"], default="lz4",
                   help="chunk compression (default lz4: fast to read; zstd: smaller)")


def cmd_record(a: argparse.Namespace) -> int:
    from sojourn.core import recording
    try:
        keys = [k if a.absolute else bus.resolve_key(a.namespace, k) for k in a.keys]
        with _session(a) as s:
            result = recording.record(s, keys, a.output, duration_s=a.for_s, encoding=a.encoding,
                                      compression=a.compression)
    except (recording.RecordingError, ValueError, OSError) as e:
        return _fail(str(e), 1)
    print(f"wrote {a.output}: {result}")
    return 0


def cmd_replay(a: argparse.Namespace) -> int:
    from sojourn.core import recording
    if not Path(a.file).exists():
        return _fail(f"no such file {a.file}")
    try:
        with _session(a) as s:
            result = recording.replay(a.file, s, rate=a.rate, fast=a.fast, topics=a.topics, loop=a.loop,
                                      namespace_remap=a.remap_namespace)
    except (recording.RecordingError, ValueError) as e:
        return _fail(str(e), 1)
    print(f"replayed {a.file}: {result}")
    return 0


def cmd_convert(a: argparse.Namespace) -> int:
    from sojourn.core import recording
    if not Path(a.file).exists():
        return _fail(f"no such file {a.file}")
    try:
        result = recording.convert(a.file, a.output, a.encoding, a.compression)
    except (recording.RecordingError, ValueError) as e:
        return _fail(str(e), 1)
    print(f"wrote {a.output} ({a.encoding}): {result['converted']} messages converted, {result['copied']} copied as "
          f"they were" + (" (the source ends without a footer: read up to its last complete chunk)"
                          if result["truncated"] else ""))
    return 0


def cmd_info(a: argparse.Namespace) -> int:
    from sojourn.core import recording
    if not Path(a.file).exists():
        return _fail(f"no such file {a.file}")
    try:
        print(recording.format_info(recording.summarize(a.file)))
    except recording.RecordingError as e:
        return _fail(str(e), 1)
    return 0


def cmd_schemas(a: argparse.Namespace) -> int:
    from sojourn.schemas.export import check, export
    if a.action == "export":
        for path in export(Path(a.dir)):
            print(path)
        return 0
    stale = check(Path(a.dir))
    for line in stale:
        print(line)
    return 1 if stale else 0


# -- parser ----------------------------------------------------------------------------------

def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole CLI; with ``argv``, the installed packages' commands are imported only when
    ``argv`` may name one (not for ``sojourn run ...``, which every plugin process is)."""
    p = argparse.ArgumentParser(prog="sojourn", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run one plugin as this process")
    r.add_argument("plugin", help="entry-point id (see `sojourn list plugins`) or module:Class")
    r.add_argument("--name", help="node name (default: the plugin id)")
    r.add_argument("-p", "--param", action="append", default=[], metavar="K=V", help="set a param (repeatable)")
    r.add_argument("--remap", action="append", default=[], metavar="PORT=KEY", help="remap an input/output")
    r.add_argument("--clock", choices=["wall", "sim"], default="wall")
    r.add_argument("--params-json", default="{}", help=argparse.SUPPRESS)
    r.add_argument("--remap-json", default="{}", help=argparse.SUPPRESS)
    _bus_args(r)
    r.set_defaults(func=cmd_run)

    fx = sub.add_parser("foxglove", help="serve the run's topics to the Foxglove app (its WebSocket protocol) and "
                        "take goals from it: the foxglove_bridge plugin as this process")
    fx.add_argument("--port", type=int, default=8765)
    fx.add_argument("--host", default="127.0.0.1", help="address to listen on (0.0.0.0: the LAN; default loopback)")
    fx.add_argument("--topics", action="append", metavar="PATTERN", help="key expression to serve, in the "
                    "namespace (repeatable; default every key)")
    fx.add_argument("--encoding", choices=["protobuf", "json"], default="protobuf",
                    help="scans, clouds, images, TF, grids, paths, poses, logs in Foxglove's protobuf schemas "
                    "(default, as recordings) or as JSON; other types are JSON")
    fx.add_argument("--urdf", metavar="FILE", help="draw this URDF's links in the 3D panel (e.g. plugins/sim/rover.urdf)")
    fx.add_argument("--clock", choices=["wall", "sim"], default="wall")
    _bus_args(fx)
    fx.set_defaults(func=cmd_foxglove)

    la = sub.add_parser("launch", help="run a launch file")
    la.add_argument("file")
    la.add_argument("--set", action="append", default=[], metavar="PLUGIN.PARAM=V", help="override a param")
    la.add_argument("--arg", action="append", default=[], metavar="NAME=V", help="set a ${NAME} argument")
    la.add_argument("--for", dest="for_s", type=float, metavar="SECONDS", help="stop after this long")
    la.add_argument("--check", action="store_true", help="validate the file and exit")
    la.set_defaults(func=cmd_launch)

    ag = sub.add_parser("agent", help="run plugins on this computer for launchers on others (docs/deployment.md)")
    ag.add_argument("--name", help=f"this computer's name in launch files (default ${bus.ENV_HOST} or the hostname)")
    ag.add_argument("--listen", action="append", metavar="ENDPOINT",
                    help=f"endpoint to listen on, repeatable (default {bus.DEFAULT_ENDPOINT}: this computer only)")
    ag.add_argument("--connect", action="append", metavar="ENDPOINT", help="router to join (a launcher, another agent)")
    ag.add_argument("--config", metavar="FILE", help="YAML: name, bus (listen, connect, tls, access_control), orphan_timeout_s")
    ag.add_argument("--orphan-timeout", type=float, metavar="SECONDS",
                    help="stop a run's plugins when its launcher has been unreachable this long (default 30)")
    ag.set_defaults(func=cmd_agent)

    b = sub.add_parser("bus", help="run a bus (Zenoh router) alone, for `sojourn run`")
    b.add_argument("--listen", action="append", metavar="ENDPOINT")
    b.set_defaults(func=cmd_bus)

    li = sub.add_parser("list", help="list installed plugins or message types")
    li.add_argument("what", choices=["plugins", "types"])
    li.set_defaults(func=cmd_list)

    n = sub.add_parser("node", help="nodes that are up, or one node's wiring, counts and params")
    n.add_argument("action", choices=["list", "info"])
    n.add_argument("name", nargs="?", help="info: the node's name, or NAMESPACE/NAME")
    _bus_args(n)
    n.set_defaults(func=cmd_node)

    t = sub.add_parser("topic", help="list keys, print messages, measure rates")
    t.add_argument("action", choices=["list", "echo", "hz", "pub"])
    t.add_argument("key", nargs="?", help="full key or key expression, e.g. demo/scan")
    t.add_argument("type", nargs="?", help="pub: message type, e.g. Twist or sojourn/Twist")
    t.add_argument("yaml", nargs="?", help="pub: the message as YAML, e.g. '{linear: {x: 0.1}}'")
    t.add_argument("-r", "--rate", type=float, default=0, help="pub: repeat at this rate (Hz)")
    t.add_argument("-c", "--count", type=int, default=0, help="echo: stop after N messages; pub: send N")
    t.add_argument("--full", action="store_true", help="echo: print whole arrays")
    t.add_argument("--window", type=int, default=1000, help="hz: messages in the statistics window")
    t.add_argument("--timeout", type=float, default=0, help="stop after this many seconds")
    _bus_args(t)
    t.set_defaults(func=cmd_topic)

    tf = sub.add_parser("tf", help="print the frame tree, or look a transform up")
    tf.add_argument("action", nargs="?", choices=["tree", "lookup"], default="tree")
    tf.add_argument("target", nargs="?")
    tf.add_argument("source", nargs="?")
    tf.add_argument("--time", type=int, default=0, help="stamp in ns (0: latest)")
    _bus_args(tf)
    tf.set_defaults(func=cmd_tf)

    rec = sub.add_parser("record", help="record keys to an MCAP file")
    rec.add_argument("keys", nargs="+", metavar="KEYEXPR",
                     help="Zenoh key expressions relative to the namespace, e.g. '**' or 'scan' or 'camera/*'")
    rec.add_argument("-o", "--output", required=True)
    rec.add_argument("--for", dest="for_s", type=float, metavar="SECONDS")
    rec.add_argument("--absolute", action="store_true", help="keys are full key expressions")
    _encoding_args(rec)
    _bus_args(rec)
    rec.set_defaults(func=cmd_record)

    rp = sub.add_parser("replay", help="republish a recording and drive the clock")
    rp.add_argument("file")
    g = rp.add_mutually_exclusive_group()
    g.add_argument("--rate", type=float, default=1.0)
    g.add_argument("--fast", action="store_true", help="as fast as possible")
    rp.add_argument("--topics", nargs="+", metavar="KEYEXPR",
                    help="Zenoh key expressions of the keys to replay (prefix match is `demo/scan$*`, any chunk `*`)")
    rp.add_argument("--loop", action="store_true")
    rp.add_argument("--remap-namespace", metavar="OLD=NEW")
    _bus_args(rp, namespace=False)
    rp.set_defaults(func=cmd_replay)

    cv = sub.add_parser("convert", help="rewrite a recording with its Foxglove-form messages in another encoding")
    cv.add_argument("file")
    cv.add_argument("-o", "--output", required=True)
    _encoding_args(cv)
    cv.set_defaults(func=cmd_convert)

    i = sub.add_parser("info", help="summarise a recording")
    i.add_argument("file")
    i.set_defaults(func=cmd_info)

    sc = sub.add_parser("schemas", help="write or check the JSON Schemas of the message types")
    sc.add_argument("action", choices=["export", "check"])
    sc.add_argument("dir", nargs="?", default=str(Path(__file__).resolve().parents[1] / "schemas" / "json"))
    sc.set_defaults(func=cmd_schemas)
    command = next((x for x in argv if not x.startswith("-")), None) if argv is not None else None
    if command is None or command not in sub.choices:
        _plugin_commands(sub)
    return p


def _plugin_commands(sub) -> None:
    """Subcommands that installed packages add through the ``sojourn.commands`` entry-point
    group: each entry point is a function that takes the subparsers and adds its own (keep its
    module light: it is imported on every ``sojourn`` call). A broken one is reported, not fatal."""
    from importlib.metadata import entry_points

    for ep in sorted(entry_points(group="sojourn.commands"), key=lambda e: e.name):
        try:
            ep.load()(sub)
        except Exception as e:  # noqa: BLE001 - a third-party bug must not take the CLI down
            print(f"sojourn: command {ep.name!r} ({ep.value}) failed to load: {e}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    a = build_parser(argv).parse_args(argv)
    a.namespace_given = any(x in ("-n", "--namespace") or x.startswith("--namespace=") for x in argv)
    return a.func(a)


if __name__ == "__main__":
    sys.exit(main())
