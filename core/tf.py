"""Coordinate frames over the bus: a listener with a local buffer, a broadcaster, the service keys.

Transforms travel as TFMessage on ``<ns>/tf`` (dynamic) and ``<ns>/tf_static`` (static). Zenoh
has no latched topics, so static transforms are also served: each broadcaster answers queries on
``<ns>/@tf_static/<node>`` with the statics it has sent, and the TF service answers
``<ns>/@tf/history`` with everything it has buffered. A listener that starts late asks both, so
it knows the whole tree at once, as a ROS tf2 listener does with latched /tf_static.
"""

from __future__ import annotations

import time

import numpy as np
import zenoh

from sojourn.core import bus, codec
from sojourn.core.clock import Clock
from sojourn.core.tf_buffer import TransformBuffer, TransformError
from sojourn.core.transforms import RigidTransform
from sojourn.schemas import Header, Quaternion, TFMessage, Transform, TransformStamped, Vector3

TF_KEY, TF_STATIC_KEY = "tf", "tf_static"
HISTORY_KEY, LOOKUP_KEY, TREE_KEY = "@tf/history", "@tf/lookup", "@tf/tree"


def to_rigid(ts: TransformStamped) -> RigidTransform:
    t, r = ts.transform.translation, ts.transform.rotation
    return RigidTransform(np.array([t.x, t.y, t.z]), np.array([r.x, r.y, r.z, r.w]))


def to_msg(parent: str, child: str, stamp_ns: int, tf: RigidTransform) -> TransformStamped:
    (x, y, z), (qx, qy, qz, qw) = tf.translation, tf.rotation
    return TransformStamped(
        header=Header(stamp=stamp_ns, frame_id=parent), child_frame_id=child,
        transform=Transform(translation=Vector3(x=x, y=y, z=z), rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)))


def insert(buffer: TransformBuffer, msg: TFMessage, static: bool) -> None:
    for ts in msg.transforms:
        buffer.set_transform(ts.header.frame_id, ts.child_frame_id, ts.header.stamp, to_rigid(ts), static=static)


def history(buffer: TransformBuffer) -> tuple[TFMessage, TFMessage]:
    """Everything buffered, as (dynamic, static) messages: what the service tells late joiners."""
    dynamic, static = [], []
    for child, edge in buffer.tree().items():
        for stamp, tf in buffer.samples(child):
            (static if edge["static"] else dynamic).append(to_msg(edge["parent"], child, stamp, tf))
    return TFMessage(transforms=dynamic), TFMessage(transforms=static)


def catch_up(buffer: TransformBuffer, session: zenoh.Session, namespace: str, history: bool = True) -> int:
    """Fill a buffer from the broadcasters' statics and (``history``) the service's buffer;
    returns how many replies were unusable."""
    selectors = [f"{namespace}/@tf_static/*"] + ([f"{namespace}/{HISTORY_KEY}/*"] if history else [])
    bad = 0
    for selector in selectors:
        for reply in session.get(selector, target=zenoh.QueryTarget.ALL, timeout=1.0):
            if reply.ok is None:
                continue
            key = str(reply.ok.key_expr)
            try:
                insert(buffer, codec.decode(reply.ok.payload.to_bytes(), TFMessage),
                       static="@tf_static" in key or key.endswith("/static"))
            except (codec.DecodeError, TransformError, ValueError):
                bad += 1
    return bad


class TfListener:
    """Keeps a local buffer of the tree. ``lookup(target, source, stamp_ns, timeout_s)`` returns
    the RigidTransform mapping points in ``source`` into ``target`` (stamp 0: the latest)."""

    def __init__(self, session: zenoh.Session, namespace: str, clock: Clock | None = None,
                 cache_time_s: float = 10.0):
        self.buffer = TransformBuffer(cache_time_s=cache_time_s)
        self.clock = clock or Clock()
        self.invalid = 0
        self._subs = [
            session.declare_subscriber(bus.resolve_key(namespace, key), self._receiver(static))
            for key, static in ((TF_KEY, False), (TF_STATIC_KEY, True))
        ]
        self._catch_up(session, namespace)

    def _receiver(self, static: bool):
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                insert(self.buffer, codec.decode(sample.payload.to_bytes(), TFMessage), static)
            except (codec.DecodeError, TransformError, ValueError):
                self.invalid += 1  # counted; a bad transform never reaches the buffer
        return on_sample

    def _catch_up(self, session: zenoh.Session, namespace: str) -> None:
        self.invalid += catch_up(self.buffer, session, namespace)

    def lookup(self, target: str, source: str, stamp_ns: int = 0, timeout_s: float = 0.0) -> RigidTransform:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                return self.buffer.lookup(target, source, stamp_ns)
            except TransformError:
                if time.monotonic() >= deadline:
                    raise
            time.sleep(0.002)

    def lookup_msg(self, target: str, source: str, stamp_ns: int = 0, timeout_s: float = 0.0) -> TransformStamped:
        if stamp_ns == 0:
            stamp_ns = self.buffer.latest_common_time(target, source)
        return to_msg(target, source, stamp_ns, self.lookup(target, source, stamp_ns, timeout_s))

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


class TfBroadcaster:
    """Publishes transforms; keeps the statics it sent and serves them to late listeners."""

    def __init__(self, session: zenoh.Session, namespace: str, node: str):
        self._pub = session.declare_publisher(bus.resolve_key(namespace, TF_KEY))
        self._pub_static = session.declare_publisher(bus.resolve_key(namespace, TF_STATIC_KEY))
        self._statics: dict[str, TransformStamped] = {}
        self.published = {TF_KEY: 0, TF_STATIC_KEY: 0}
        self.keys = {TF_KEY: bus.resolve_key(namespace, TF_KEY), TF_STATIC_KEY: bus.resolve_key(namespace, TF_STATIC_KEY)}
        self._key = f"{namespace}/@tf_static/{node}"
        self._queryable = session.declare_queryable(self._key, self._on_query)

    def send(self, transforms: list[TransformStamped] | TransformStamped, static: bool = False) -> None:
        if isinstance(transforms, TransformStamped):
            transforms = [transforms]
        msg = TFMessage(transforms=list(transforms))
        if static:
            self._statics.update({t.child_frame_id: t for t in transforms})
        (self._pub_static if static else self._pub).put(codec.encode(msg))
        self.published[TF_STATIC_KEY if static else TF_KEY] += 1

    def _on_query(self, query: zenoh.Query) -> None:
        query.reply(self._key, codec.encode(TFMessage(transforms=list(self._statics.values()))))


class PoseAtStamp:
    """For a sensor that samples at the rover's pose: ``pose(stamp)`` is ``target ← source`` at
    that stamp (waiting up to ``timeout_s`` for it to arrive), or None while the tree lacks it —
    then the sample is skipped, which is logged once, not at every sample."""

    def __init__(self, listener: TfListener, log, target: str, source: str, timeout_s: float, what: str):
        self.listener, self.log = listener, log
        self.target, self.source, self.timeout_s, self.what = target, source, timeout_s, what
        self.skipped = 0

    def __call__(self, stamp_ns: int) -> RigidTransform | None:
        try:
            return self.listener.lookup(self.target, self.source, stamp_ns, timeout_s=self.timeout_s)
        except TransformError as e:
            if self.skipped == 0:
                self.log.warning("no %s pose in %s yet, skipping %s until there is: %s",
                                 self.source, self.target, self.what, e)
            self.skipped += 1
            return None
