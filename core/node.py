"""The runtime around one plugin instance: its Zenoh session, queues, timers and main loop.

Zenoh delivers samples on its own threads; they only append the raw payload to the input's
bounded queue. The node's main thread decodes, validates and hands each message to its
handler, and fires timers, so plugins are single-threaded and a slow handler costs dropped
old messages (counted) rather than unbounded memory.
"""

from __future__ import annotations

import heapq
import json
import logging
import os
import queue
import signal
import sys
import threading
import time
from collections import deque
from typing import Any, Callable

import zenoh
from pydantic import BaseModel

from sojourn.core import bus, codec
from sojourn.core.clock import CLOCK_KEY, Clock, ClockSource
from sojourn.core.message import Message
from sojourn.core.plugin import Plugin

_WAKE = object()
_SIGNALLED = object()   # queued by the signal handler: stop (the main loop sets _stop, not the handler)
LOG_KEY = "log"
_RATE_LIMIT_S = 5.0
# glibc's mallopt parameters (malloc.h) and the values a node runs with; see tune_allocator.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD, TRIM_THRESHOLD = 4 << 20, 64 << 20


def tune_allocator() -> bool:
    """Serve allocations under 4 MiB from the heap and keep up to 64 MiB of it when freed.

    glibc maps every large block (a received image, a point cloud, its encoded copy) fresh from
    the kernel and unmaps it when freed, so each message pays a page fault per 4 kB touched: a
    640×360 float32 image's 225 pages, several times per hop. Reused heap memory has none (the
    bus benchmark's image throughput: 33–41 % of raw Zenoh's without this, 49–61 % with it, in
    interleaved runs). The price is memory that stays with the process after a peak.
    ``SOJOURN_MALLOC_TUNE=0`` leaves glibc's defaults; other C libraries are left alone.
    Returns whether it was applied."""
    if os.environ.get("SOJOURN_MALLOC_TUNE", "1") == "0" or not sys.platform.startswith("linux"):
        return False
    import ctypes
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False  # not glibc
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))


class _Subscription:
    """One bounded input queue fed by a Zenoh subscriber."""

    def __init__(self, rt: "NodeRuntime", name: str, key: str, msg_type: type[Message] | None,
                 depth: int, handler: Callable[..., None], raw: bool, max_bytes: int | None = None):
        self.rt, self.name, self.key, self.type = rt, name, key, msg_type
        self.handler, self.raw = handler, raw
        self.depth, self.max_bytes, self.bytes = depth, max_bytes, 0
        self.buffer: deque = deque()
        self.lock = threading.Lock()
        self.received = self.dropped = self.invalid = 0
        self._last_drop_log = self._last_invalid_log = -_RATE_LIMIT_S
        # A key without wildcards is every sample's key: no need to ask Zenoh for it each time.
        self._fixed_key = key if "*" not in key and "$" not in key else None
        self.sub = rt.session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:  # Zenoh thread
        item = (sample.payload.to_bytes(), self._fixed_key or str(sample.key_expr), self.rt.clock.now())
        with self.lock:
            self.received += 1
            self.buffer.append(item)
            self.bytes += len(item[0])
            dropped = self.dropped
            while len(self.buffer) > self.depth or (
                    self.max_bytes is not None and self.bytes > self.max_bytes and len(self.buffer) > 1):
                self.bytes -= len(self.buffer.popleft()[0])
                self.dropped += 1
            dropping = self.dropped > dropped
        self.rt._ready.put(self)
        if dropping:
            self._log_drops()

    def dispatch_one(self) -> None:
        with self.lock:
            if not self.buffer:
                return  # its token outlived a message the bounded queue dropped
            payload, key, recv_ns = self.buffer.popleft()
            self.bytes -= len(payload)
        if self.raw:
            self.handler(payload, key, recv_ns)
            return
        try:
            msg = codec.decode(payload, self.type)
        except codec.DecodeError as e:
            self.invalid += 1
            now = time.monotonic()
            if now - self._last_invalid_log > _RATE_LIMIT_S or self.invalid == 1:
                self._last_invalid_log = now
                self.rt.log.warning("dropped invalid message on %s (input %r, %d so far): %s",
                                    key, self.name, self.invalid, e)
            return
        self.handler(msg) if self.type is not None else self.handler(msg, key)

    def _log_drops(self) -> None:  # Zenoh thread, rate-limited
        now = time.monotonic()
        if now - self._last_drop_log > _RATE_LIMIT_S:
            self._last_drop_log = now
            # A keep-last-1 input asked for only the newest message: its drops are by design.
            log = self.rt.log.debug if self.depth == 1 else self.rt.log.warning
            bound = f"queue {self.depth}" + (f", {self.max_bytes / 2**20:.1f} MiB" if self.max_bytes else "")
            log("input %r (%s) fell behind: dropping the oldest messages (%d so far; %s)",
                self.name, self.key, self.dropped, bound)

    def stats(self) -> dict[str, Any]:
        return {"key": self.key, "type": self.type.__type_name__ if self.type else "*",
                "received": self.received, "dropped": self.dropped, "invalid": self.invalid,
                "queue": self.depth, "queue_bytes": self.max_bytes}


class _Output:
    def __init__(self, rt: "NodeRuntime", key: str, msg_type: type[Message], block: bool = False):
        self.key, self.type = key, msg_type
        self.pub = rt.session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.BLOCK if block else None)
        self.published = 0

    def put(self, msg: Message) -> None:
        if not isinstance(msg, self.type):
            raise TypeError(f"output {self.key} carries {self.type.__type_name__}, not {type(msg).__name__}")
        self.pub.put(codec.encode(msg))
        self.published += 1


class NodeRuntime:
    """Runs one plugin: ``NodeRuntime(...).run()`` returns the process exit status."""

    def __init__(self, plugin_cls: type[Plugin], name: str, params: BaseModel, *,
                 namespace: str = bus.DEFAULT_NAMESPACE, remap: dict[str, str] | None = None,
                 endpoint: str | None = None, clock: ClockSource = "wall", plugin_id: str = ""):
        self.plugin_cls, self.name, self.namespace = plugin_cls, bus.check_name(name, "node name"), namespace
        self.plugin_id = plugin_id or plugin_cls.__name__
        self.params, self.remap = params, dict(remap or {})
        self.log = _node_logger(name)
        self.clock = Clock(clock)
        self.endpoint = endpoint
        self._ready: queue.SimpleQueue = queue.SimpleQueue()
        self._timers: list[list] = []
        self._timer_seq = 0
        self._stop = threading.Event()
        self._signalled = False
        self._subs: list[_Subscription] = []
        self._outputs: dict[str, _Output] = {}
        self.keys: dict[str, str] = {}
        self._tf_listener = self._tf_broadcaster = None
        self.started_ns = time.time_ns()
        unknown = set(self.remap) - set(plugin_cls.inputs) - set(plugin_cls.outputs)
        if unknown:
            raise ValueError(f"remap of unknown input/output {sorted(unknown)}; {plugin_cls.__name__} has "
                             f"inputs {sorted(plugin_cls.inputs)} and outputs {sorted(plugin_cls.outputs)}")

    # -- wiring ------------------------------------------------------------------------------
    def resolve(self, port: str, default_key: str | None) -> str:
        return bus.resolve_key(self.namespace, self.remap.get(port, default_key or port))

    def subscribe(self, key: str, handler: Callable[..., None], msg_type: type[Message] | None = None,
                  queue_depth: int = 10, raw: bool = False, name: str | None = None,
                  queue_bytes: int | None = None) -> None:
        self._subs.append(_Subscription(self, name or key, key, msg_type, queue_depth, handler, raw, queue_bytes))

    def publish(self, output: str, msg: Message) -> None:
        try:
            out = self._outputs[output]
        except KeyError:
            raise KeyError(f"{self.plugin_cls.__name__} has no output {output!r}; declared: {sorted(self._outputs)}") from None
        out.put(msg)

    def add_timer(self, period_s: float, callback: Callable[[], None]) -> None:
        if period_s <= 0:
            raise ValueError("a timer period must be positive")
        period = int(period_s * 1e9)
        self._timer_seq += 1
        now = self.clock.now()
        # Before the first Clock message sim time is unknown: start counting from that message.
        deadline = -1 if self.clock.is_sim and now == 0 else now + period
        heapq.heappush(self._timers, [deadline, self._timer_seq, period, callback])
        self._ready.put(_WAKE)

    def tf_listener(self):
        if self._tf_listener is None:
            from sojourn.core.tf import TfListener
            self._tf_listener = TfListener(self.session, self.namespace, self.clock)
        return self._tf_listener

    def tf_broadcaster(self):
        if self._tf_broadcaster is None:
            from sojourn.core.tf import TfBroadcaster
            self._tf_broadcaster = TfBroadcaster(self.session, self.namespace, self.name)
        return self._tf_broadcaster

    def request_stop(self) -> None:
        self._stop.set()
        self._ready.put(_WAKE)

    def fail(self, reason: str) -> None:
        """End the node with exit status 1 after logging why (for errors it cannot go on after)."""
        self.log.error("%s", reason)
        self._failed = True
        self.request_stop()

    # -- life --------------------------------------------------------------------------------
    def run(self, install_signals: bool = True) -> int:
        # SIGTERM keeps its default until the session is open: a launcher that dies while this
        # process is still connecting (its PR_SET_PDEATHSIG is SIGTERM) ends it at once, where a
        # Python handler could run only once Zenoh's connect gives up (seconds later).
        if install_signals:
            self._install_signal_handlers(signal.SIGINT)
        tune_allocator()
        try:
            self.session = bus.open_peer(self.endpoint)
        except bus.BusError as e:
            self.log.error("%s", e)
            return 3
        if install_signals:
            self._install_signal_handlers(signal.SIGTERM)
        status = 0
        plugin = None
        try:
            self._declare()
            plugin = self.plugin_cls(self, self.params)
            for port, spec in self.plugin_cls.inputs.items():
                self.subscribe(self.keys[port], getattr(plugin, f"on_{port}"), spec.type, spec.queue, name=port,
                               queue_bytes=spec.queue_bytes)
            plugin.on_start()
            self._token = self.session.liveliness().declare_token(bus.node_token_key(self.namespace, self.name))
            self.log.debug("up: %s", self.keys)
            self._spin()
        except Exception:
            self.log.exception("plugin %s crashed", self.name)
            status = 1
        finally:
            if plugin is not None:
                try:
                    plugin.on_stop()
                except Exception:
                    self.log.exception("on_stop of %s failed", self.name)
                    status = status or 1
            self._close()
        return status or (1 if getattr(self, "_failed", False) else 0)

    def _declare(self) -> None:
        cls = self.plugin_cls
        for port, spec in {**cls.inputs, **cls.outputs}.items():
            self.keys[port] = self.resolve(port, spec.key)
        for port, spec in cls.outputs.items():
            self._outputs[port] = _Output(self, self.keys[port], spec.type, spec.block)
        self._log_pub = self.session.declare_publisher(bus.resolve_key(self.namespace, LOG_KEY))
        self.log.addHandler(_BusLogHandler(self))
        if self.clock.is_sim:
            self.clock.on_change(lambda: self._ready.put(_WAKE))
            # Clock messages set time as they arrive, not when the main loop gets to them.
            self._clock_sub = self.session.declare_subscriber(
                bus.resolve_key(self.namespace, CLOCK_KEY), self._on_clock)
        self._info = self.session.declare_queryable(bus.node_token_key(self.namespace, self.name), self._on_info_query)

    def _on_clock(self, sample: zenoh.Sample) -> None:  # Zenoh thread
        from sojourn.schemas import Clock as ClockMsg
        try:
            self.clock.set_sim_time(codec.decode(sample.payload.to_bytes(), ClockMsg).clock)
        except codec.DecodeError as e:
            self.log.warning("dropped invalid clock message on %s: %s", sample.key_expr, e)

    def _spin(self) -> None:
        while not self._stop.is_set():
            timeout = self._fire_timers()
            try:
                item = self._ready.get(timeout=0.5 if timeout is None else min(timeout, 0.5))
            except queue.Empty:
                continue
            if item is _SIGNALLED:
                self._stop.set()
            elif item is not _WAKE:
                item.dispatch_one()

    def _fire_timers(self) -> float | None:
        """Run due timers; wall seconds until the next one (None: wait for a wake-up)."""
        while self._timers and not self._stop.is_set():
            now = self.clock.now()
            timer = self._timers[0]
            deadline, _, period, callback = timer
            if deadline < 0:
                if now == 0:
                    return None
                timer[0] = now + period
                heapq.heapify(self._timers)
                continue
            if deadline - now > 2 * period:  # sim time jumped back (a replay restarted)
                timer[0] = now + period
                heapq.heapify(self._timers)
                continue
            if deadline > now:
                return self.clock.seconds_until(deadline)
            # Catch up without firing a burst after a stall: the next deadline is in the future.
            timer[0] = deadline + period * max(1, (now - deadline) // period + 1)
            heapq.heapreplace(self._timers, timer)
            callback()
        return None

    def _on_info_query(self, query: zenoh.Query) -> None:
        # Reply on our own key: replies on the query's wildcard would be merged into one.
        query.reply(bus.node_token_key(self.namespace, self.name), json.dumps(self.info()).encode())

    def info(self) -> dict[str, Any]:
        outputs = {name: {"key": o.key, "type": o.type.__type_name__, "published": o.published}
                   for name, o in self._outputs.items()}
        if self._tf_broadcaster is not None:
            b = self._tf_broadcaster
            outputs.update({k: {"key": b.keys[k], "type": "sojourn/TFMessage", "published": n}
                            for k, n in b.published.items() if n})
        return {
            "name": self.name, "plugin": self.plugin_id, "namespace": self.namespace,
            "host": bus.host_name(), "pid": os.getpid(), "started_ns": self.started_ns,
            "clock": self.clock.source,
            "inputs": {s.name: s.stats() for s in self._subs},
            "outputs": outputs,
            "timers": sorted(t[2] * 1e-9 for t in list(self._timers)),
            "params": self._params_json(),
        }

    def _params_json(self) -> dict[str, Any]:
        try:
            return self.params.model_dump(mode="json")
        except ValueError as e:  # a third-party field pydantic cannot write as JSON: say so, keep the rest
            return {"(unavailable)": str(e).splitlines()[0]}

    def _close(self) -> None:
        for name in ("_token", "_info"):
            obj = getattr(self, name, None)
            if obj is not None:
                try:
                    obj.undeclare()
                except zenoh.ZError:
                    pass
        try:
            self.session.close()
        except zenoh.ZError:
            pass

    def _install_signal_handlers(self, *signums: int) -> None:
        def on_signal(signum: int, _frame: Any) -> None:
            # No locks in here: Python runs a handler between any two bytecodes of the main
            # thread, also inside an earlier handler's Event.set(), whose lock it then waits for
            # forever (seen: a node that never exited after SIGINT and its parent's SIGTERM).
            # SimpleQueue.put is reentrant; the main loop does the rest.
            if self._signalled:  # a second signal: the user means it
                os._exit(128 + signum)
            self._signalled = True
            self._ready.put(_SIGNALLED)
        for signum in signums:
            signal.signal(signum, on_signal)


class _BusLogHandler(logging.Handler):
    """Mirrors a node's log records (INFO and up) as Log messages on the ``log`` key, like /rosout."""

    def __init__(self, rt: NodeRuntime):
        super().__init__(logging.INFO)
        self.rt = rt

    def emit(self, record: logging.LogRecord) -> None:
        from sojourn.schemas import Log
        try:
            msg = Log(stamp=self.rt.clock.now(), level=record.levelno, name=self.rt.name,
                      msg=record.getMessage(), file=record.pathname, function=record.funcName, line=record.lineno)
            self.rt._log_pub.put(codec.encode(msg))
        except Exception:  # logging must never take the node down
            pass


def _node_logger(name: str) -> logging.Logger:
    log = logging.getLogger(f"sojourn.node.{name}")
    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
        log.addHandler(handler)
        log.propagate = False
    log.setLevel(os.environ.get("SOJOURN_LOG_LEVEL", "INFO").upper())
    return log
