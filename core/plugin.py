"""What a plugin author writes: one class with params, named inputs and outputs, and handlers.

    class ScanMonitor(Plugin):
        '''Logs the nearest obstacle of each scan.'''           # shown by `sojourn list plugins`

        class Params(BaseModel):
            warn_below_m: float = Field(0.5, gt=0, description="distance that counts as close")

        inputs = {"scan": Input(LaserScan, queue=1)}            # handler: on_scan(self, msg)
        outputs = {"nearest": Output(PoseStamped)}

        def on_start(self):
            self.every(1.0, self.report)

        def on_scan(self, msg: LaserScan):
            ...
            self.publish("nearest", pose)

The names of inputs and outputs are also their default keys (relative to the run's namespace);
a launch file remaps them. Handlers and timers all run on the node's one main thread, so a
plugin needs no locks. Each plugin runs as its own process (see ``sojourn.core.node``).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, ClassVar

from pydantic import BaseModel, ConfigDict

from sojourn.core.message import Message

if TYPE_CHECKING:
    import zenoh

    from sojourn.core.node import NodeRuntime
    from sojourn.core.tf import TfListener


class NoParams(BaseModel):
    model_config = ConfigDict(extra="forbid")


@dataclass(frozen=True)
class Input:
    """A typed input. ``queue`` is the keep-last depth: when the handler falls behind, the oldest
    waiting message is dropped (counted, and logged at most every few seconds). ``queue_bytes``
    also bounds the payload bytes waiting (the newest message is always kept): for inputs of
    large messages, where a count alone could hold gigabytes."""

    type: type[Message]
    key: str | None = None
    queue: int = 10
    queue_bytes: int | None = None

    def __post_init__(self) -> None:
        if self.queue < 1:
            raise ValueError("an input queue holds at least one message")
        if self.queue_bytes is not None and self.queue_bytes < 1:
            raise ValueError("an input's byte bound must be positive")


@dataclass(frozen=True)
class Output:
    """A typed output. ``block``: when the link to a subscriber is congested, wait instead of
    dropping the message (Zenoh's default): for outputs of which every message counts, such as a
    sensor's samples in a lockstep recording, at the price of stalling the publisher meanwhile."""

    type: type[Message]
    key: str | None = None
    block: bool = False


class Plugin:
    """Base class of every plugin. Subclasses declare ``Params``, ``inputs``, ``outputs`` and
    implement ``on_<input>(msg)`` for each input, plus optional ``on_start``/``on_stop``."""

    Params: ClassVar[type[BaseModel]] = NoParams
    inputs: ClassVar[dict[str, Input]] = {}
    outputs: ClassVar[dict[str, Output]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        for name in cls.inputs:
            if not callable(getattr(cls, f"on_{name}", None)):
                raise TypeError(f"{cls.__name__} declares input {name!r} but has no on_{name}(self, msg) handler")
        if cls.Params is not NoParams and cls.Params.model_config.get("extra") != "forbid":
            # A misspelt param in a launch file must be an error, not silently ignored.
            cls.Params.model_config["extra"] = "forbid"
            cls.Params.model_rebuild(force=True)

    def __init__(self, runtime: "NodeRuntime", params: BaseModel):
        self._rt = runtime
        self.params = params
        self.name: str = runtime.name
        self.namespace: str = runtime.namespace
        self.log: logging.Logger = runtime.log

    @classmethod
    def description(cls) -> str:
        doc = (cls.__doc__ or "").strip()
        return doc.splitlines()[0] if doc else ""

    # -- hooks -------------------------------------------------------------------------------
    def on_start(self) -> None:
        """Called once the node's inputs and outputs are declared, before any message."""

    def on_stop(self) -> None:
        """Called once on shutdown, after the last handler."""

    # -- services the runtime provides -------------------------------------------------------
    def now(self) -> int:
        """Nanoseconds of the run's clock (wall, or sim time from the ``clock`` key)."""
        return self._rt.clock.now()

    def publish(self, output: str, msg: Message) -> None:
        self._rt.publish(output, msg)

    def say(self, what: str, fmt: str, *args, level: str = "warning", every_s: float = 5.0) -> None:
        """Log ``fmt % args`` at most every ``every_s`` seconds (wall) per ``what``: a bad input
        stream is reported, not allowed to flood the log."""
        said = self.__dict__.setdefault("_said", {})
        now = time.monotonic()
        if now - said.get(what, -math.inf) >= every_s:
            said[what] = now
            getattr(self.log, level)(fmt, *args)

    def missing_nodes(self, names, timeout_s: float, stop=None) -> set[str]:
        """Wait until the nodes ``names`` of this namespace are up (their liveliness tokens), for at
        most ``timeout_s`` of wall time or until the event ``stop`` is set; the names still missing."""
        deadline, missing = time.monotonic() + timeout_s, set(names)
        while missing and not (stop is not None and stop.is_set()):
            missing -= {str(r.ok.key_expr).rsplit("/", 1)[1]
                        for r in self.session.liveliness().get(f"{self.namespace}/@node/*", timeout=1.0) if r.ok}
            if not missing or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        return missing

    def every(self, period_s: float, callback: Callable[[], None]) -> None:
        """Call ``callback`` every ``period_s`` seconds of the run's clock."""
        self._rt.add_timer(period_s, callback)

    def subscribe(self, keyexpr: str, handler: Callable[..., None], type: type[Message] | None = None,
                  queue: int = 100, raw: bool = False, queue_bytes: int | None = None) -> None:
        """Subscribe at run time to a key expression (absolute, e.g. ``self.namespace + "/**"``).
        ``handler(msg)`` when ``type`` is given, ``handler(msg, key)`` for any registered type,
        or ``handler(payload_bytes, key, receive_ns)`` with ``raw=True`` (no decoding). The queue
        is bounded as an :class:`Input`'s."""
        self._rt.subscribe(keyexpr, handler, type, queue, raw, queue_bytes=queue_bytes)

    @property
    def session(self) -> "zenoh.Session":
        """The node's Zenoh session, for what the declarations above do not cover (queryables,
        queries). Prefer inputs and outputs: they are typed, counted and remappable."""
        return self._rt.session

    def key(self, name: str) -> str:
        """The full key an input or output resolved to (after namespace and remaps)."""
        return self._rt.keys[name]

    @property
    def tf(self) -> "TfListener":
        """A TF client with a local buffer: ``self.tf.lookup(target, source, stamp_ns)``."""
        return self._rt.tf_listener()

    def send_transforms(self, transforms: list, static: bool = False) -> None:
        """Broadcast TransformStamped messages on ``tf`` (or latched on ``tf_static``)."""
        self._rt.tf_broadcaster().send(transforms, static=static)
