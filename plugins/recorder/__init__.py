"""The recorder plugin: the run's messages into an MCAP file (see ``sojourn.core.recording``)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, Field

from sojourn.core import bus, codec
from sojourn.core.node import LOG_KEY
from sojourn.core.plugin import Plugin
from sojourn.core.recording import McapRecorder, RecordingError, StaticCatchUp
from sojourn.schemas import Log


class Recorder(Plugin):
    """Records the run's messages to an MCAP file that opens in Foxglove and replays with `sojourn replay`."""

    class Params(BaseModel):
        output: str = Field("recordings/%Y%m%d-%H%M%S.mcap",
                            description="file to write, strftime patterns expanded; an existing file is replaced")
        topics: list[str] = Field(default_factory=lambda: ["**"], min_length=1,
                                  description="key expressions relative to the namespace ('/' prefix: absolute); "
                                              "overlapping ones record a message twice")
        encoding: Literal["protobuf", "json"] = Field(
            "protobuf", description="how the types with a Foxglove schema (scans, clouds, images, grids, TF, "
                                    "paths, poses, logs) are written: protobuf (arrays as raw bytes, 10-25x faster "
                                    "to decode) or JSON (arrays as base64 text); other types are JSON either way")
        compression: Literal["lz4", "zstd", "none"] = Field(
            "lz4", description="chunk compression: with lz4 a depth cloud reads 3x faster than with zstd, "
                               "and chunks lz4 shrinks by < 20 % (camera images, clouds) are stored raw "
                               "(docs/benchmarks.md); zstd makes JSON and images 15-30 % smaller")
        flush_period_s: float = Field(1.0, gt=0, description="the file is flushed at least this often; "
                                                              "a crash loses about this much")
        queue: int = Field(1000, ge=1, description="receive queue per topic expression; when writing falls "
                                                   "behind, the oldest messages are dropped (counted)")
        queue_mb: float = Field(512.0, gt=0, description="the same queue's bound in MiB of payload (2 MB depth "
                                                         "clouds would make 1000 messages 2 GB)")

    def on_start(self) -> None:
        path = Path(time.strftime(self.params.output)).expanduser()
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists():
            self.log.warning("replacing %s", path)
        keys = [bus.resolve_key(self.namespace, t) for t in self.params.topics]
        self._log_key = bus.resolve_key(self.namespace, LOG_KEY)
        self.rec = McapRecorder(path, {"namespace": self.namespace, "node": self.name, "topics": " ".join(keys),
                                       "started_ns": self.now()}, self.params.flush_period_s,
                                encoding=self.params.encoding, compression=self.params.compression)
        for key in keys:  # wildcards never match `@` chunks, so node tokens and TF services stay out
            self.subscribe(key, self.on_payload, raw=True, queue=self.params.queue,
                           queue_bytes=int(self.params.queue_mb * 2**20))
        # Statics sent before we subscribed are asked for now and whenever a node may have started.
        statics = StaticCatchUp(self.session, keys)
        statics.poll(self.rec, self.now())
        self.every(2.0, lambda: statics.poll(self.rec, self.now()))
        self.log.info("recording %s to %s", ", ".join(keys), path)

    def on_payload(self, payload: bytes, key: str, receive_ns: int) -> None:
        if key == self._log_key and self._is_own_log(payload):
            return  # our own log records would describe the recording inside itself
        try:
            self.rec.write_payload(key, payload, receive_ns)
        except RecordingError as e:  # a full disk, say: the message says what the file still holds
            self._rt.fail(str(e))

    def _is_own_log(self, payload: bytes) -> bool:
        try:
            return codec.decode(payload, Log).name == self.name
        except codec.DecodeError:
            return False

    def on_stop(self) -> None:
        rec = getattr(self, "rec", None)
        if rec is not None:
            failed = rec._error is not None
            rec.close()
            if failed:
                return
            self.log.info("wrote %s: %d messages on %d keys", rec.path, rec.count, len(rec.counts))
