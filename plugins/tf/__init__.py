"""The TF service: one process that buffers the frame tree and answers lookups over Zenoh."""

from __future__ import annotations

import json

import zenoh
from pydantic import BaseModel, Field

from sojourn.core import codec
from sojourn.core.plugin import Input, Plugin
from sojourn.core.tf import HISTORY_KEY, LOOKUP_KEY, TREE_KEY, catch_up, history, insert, to_msg
from sojourn.core.tf_buffer import TransformBuffer, TransformError
from sojourn.schemas import TFMessage


class TfService(Plugin):
    """Buffers transforms from tf/tf_static and answers lookups, tree and history queries."""

    class Params(BaseModel):
        cache_time_s: float = Field(10.0, gt=0, description="how much dynamic history each edge keeps")

    inputs = {
        "tf": Input(TFMessage, queue=1000),
        "tf_static": Input(TFMessage, queue=1000),
    }

    def on_start(self) -> None:
        self.buffer = TransformBuffer(cache_time_s=self.params.cache_time_s)
        self.rejected = 0
        session = self.session
        self._queryables = [
            session.declare_queryable(f"{self.namespace}/{LOOKUP_KEY}", self._on_lookup),
            session.declare_queryable(f"{self.namespace}/{TREE_KEY}", self._on_tree),
            session.declare_queryable(f"{self.namespace}/{HISTORY_KEY}/*", self._on_history),
        ]
        # Statics sent before this service started (or restarted) are still served by their senders.
        catch_up(self.buffer, session, self.namespace, history=False)

    def on_tf(self, msg: TFMessage) -> None:
        self._insert(msg, static=False)

    def on_tf_static(self, msg: TFMessage) -> None:
        self._insert(msg, static=True)

    def _insert(self, msg: TFMessage, static: bool) -> None:
        try:
            insert(self.buffer, msg, static)
        except (TransformError, ValueError) as e:
            self.rejected += 1
            self.log.warning("rejected transform: %s", e)

    # Queries arrive on Zenoh threads; the buffer is thread-safe.
    def _on_lookup(self, query: zenoh.Query) -> None:
        p = query.parameters
        target, source = p.get("target"), p.get("source")
        if not target or not source:
            query.reply_err("usage: @tf/lookup?target=FRAME;source=FRAME[;time=NS]".encode())
            return
        try:
            stamp = int(p.get("time") or 0) or self.buffer.latest_common_time(target, source)
            tf = self.buffer.lookup(target, source, stamp)
        except (TransformError, ValueError) as e:
            query.reply_err(str(e).encode())
            return
        query.reply(query.key_expr, codec.encode(to_msg(target, source, stamp, tf)))

    def _on_tree(self, query: zenoh.Query) -> None:
        body = {"tree": self.buffer.tree(), "text": self.buffer.format_tree()}
        query.reply(query.key_expr, json.dumps(body).encode())

    def _on_history(self, query: zenoh.Query) -> None:
        dynamic, static = history(self.buffer)
        query.reply(f"{self.namespace}/{HISTORY_KEY}/dynamic", codec.encode(dynamic))
        query.reply(f"{self.namespace}/{HISTORY_KEY}/static", codec.encode(static))

    def on_stop(self) -> None:
        for q in getattr(self, "_queryables", []):
            q.undeclare()
