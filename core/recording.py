"""Recordings: MCAP files that open in the Foxglove app and replay into the same messages.

One MCAP channel per recorded key (and type): channel topic = the full Zenoh key, channel
metadata ``{"sojourn_type": "sojourn/LaserScan"}``. A type Foxglove has a schema for (LaserScan,
PointCloud, RawImage, Grid, FrameTransforms, ...) is written in that Foxglove form, as protobuf by
default (:mod:`sojourn.core.foxglove_protobuf`: arrays as raw bytes) or as JSON with
``encoding="json"`` (:mod:`sojourn.core.foxglove`); every other type as the JSON of its model. A
payload whose type this process does not know, or that fails validation, is kept as its raw wire
bytes (message encoding ``sojourn``), so nothing received is lost. Either way the Foxglove app
opens the file, and ``read_messages`` gives back the exact messages. ``log_time`` is the receive
time on the run's clock, ``publish_time`` the header stamp.

Chunks are compressed (lz4 by default, zstd or none; with lz4 a chunk it hardly shrinks, such as
camera images or float clouds, is stored raw: see :data:`LZ4_MIN_SAVING`) and closed at least every
``flush_period_s``, so a recorder that is killed loses about that much; :func:`read_messages`
reads such a file (it has no footer) up to its last complete chunk and warns instead of failing.
"""

from __future__ import annotations

import io
import logging
import os
import queue
import struct
import threading
import time
from contextlib import contextmanager
from importlib import metadata as _pkg
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import lz4.frame
import zenoh
import zstandard
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message as McapMessage, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from zlib_ng import zlib_ng

from sojourn.core import bus, codec, foxglove, foxglove_protobuf
from sojourn.core.clock import CLOCK_KEY
from sojourn.core.message import Message, message_type
from sojourn.core.signals import Flag, stop_on_signals

log = logging.getLogger("sojourn.recording")

TYPE_KEY = "sojourn_type"     # channel metadata: the sojourn type name
RAW_ENCODING = "sojourn"      # message encoding of raw wire payloads
CLOCK_TYPE = "sojourn/Clock"
TF_STATIC_KEY = "tf_static"
_MAGIC = bytes([0x89]) + b"MCAP0\r\n"
# What a torn tail looks like to the mcap reader: short reads, bad lengths, bad zstd frames, bad CRCs,
# bad lz4 frames (lz4.frame raises RuntimeError).
_TORN = (McapError, EOFError, struct.error, ValueError, zstandard.ZstdError, RuntimeError)
ENCODINGS = ("protobuf", "json")  # how the types with a Foxglove form are written (docs/messages.md)
# Chunk compression: lz4 decompresses 5-13x faster than zstd, which saves only ~12 % on a depth
# cloud (float coordinates hardly compress); zstd makes JSON and images smaller. Foxglove opens all.
COMPRESSIONS = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD, "none": CompressionType.NONE}
# With lz4, a chunk that it shrinks by less than this share is stored as it is (MCAP compresses
# per chunk; Foxglove reads either). Break-even on a SATA SSD: reading a fifth more of a chunk at
# ~0.5 GB/s costs about what lz4's decompression of all of it at ~2.5 GB/s (measured here) does;
# from the page cache the raw chunk always wins. Camera images (lz4 saves ~16 %) and float
# clouds (~0 %) go raw; depth images (~25 %), TF, odometry and JSON stay compressed.
LZ4_MIN_SAVING = 0.2


_CODECS = {foxglove.ENCODING: foxglove, foxglove_protobuf.ENCODING: foxglove_protobuf}


def record_codec(type_name: str, encoding: str = "protobuf"):
    """The module that writes ``type_name`` in a recording of ``encoding``: protobuf for a type
    with a Foxglove form when the recording is protobuf, JSON otherwise. Both have ``to_record``
    and ``from_record``."""
    return foxglove_protobuf if encoding == "protobuf" and foxglove_protobuf.has_form(type_name) else foxglove


def _strings(metadata: dict[str, Any]) -> dict[str, str]:
    return {str(k): str(v) for k, v in metadata.items()}


class RecordingError(RuntimeError):
    """A recording cannot be written or read."""


def _library() -> str:
    try:
        return f"sojourn {_pkg.version('sojourn')}"
    except _pkg.PackageNotFoundError:
        return "sojourn"


# -- writing -----------------------------------------------------------------------------------

class _PackedChunkIndexes:
    """The writer's chunk indexes as the bytes they will be in the summary.

    mcap's Writer keeps one ChunkIndex object per chunk until ``finish()`` (~1.6 kB each with 20
    channels), so an hour's recording flushed every second grows its recorder by tens of MiB;
    packed, a chunk costs its ~10 bytes per channel. The writer only appends to this list and
    iterates it once to write the summary."""

    def __init__(self) -> None:
        self._data = bytearray()

    def append(self, index: Any) -> None:
        builder = RecordBuilder()
        index.write(builder)
        self._data += builder.end()

    def __iter__(self) -> Iterator["_PackedChunkIndexes"]:
        yield self

    def write(self, builder: RecordBuilder) -> None:
        builder.write(self._data)


class _ChunkWriter(Writer):
    """mcap's Writer, but with lz4 a chunk that compresses by less than :data:`LZ4_MIN_SAVING`
    is written uncompressed.

    The writer's chunk finalisation is private; this overrides it by its mangled name, tries
    lz4 on the chunk's bytes and, when it does not pay, has the writer store that chunk raw.
    A mcap version whose writer is laid out otherwise keeps plain lz4 (checked at start)."""

    def __init__(self, stream: Any, chunk_size: int, compression: CompressionType):
        super().__init__(stream, chunk_size=chunk_size, compression=compression)
        self.raw_chunks = self.compressed_chunks = 0
        builder = getattr(self, "_Writer__chunk_builder", None)
        self._adaptive = (compression == CompressionType.LZ4 and hasattr(self, "_Writer__compression")
                          and hasattr(getattr(builder, "record_writer", None), "_buffer"))
        if compression == CompressionType.LZ4 and not self._adaptive:
            log.debug("mcap %s: every chunk lz4-compressed (the writer changed)", _pkg.version("mcap"))

    def _Writer__finalize_chunk(self) -> None:
        builder = self._Writer__chunk_builder
        if not self._adaptive or not builder or builder.num_messages == 0:
            return super()._Writer__finalize_chunk()
        data = builder.record_writer._buffer.getbuffer()
        pays = len(lz4.frame.compress(data)) <= (1 - LZ4_MIN_SAVING) * len(data)
        del data  # a BytesIO cannot be written to while a view of it is held
        self.compressed_chunks += pays
        self.raw_chunks += not pays
        self._Writer__compression = CompressionType.LZ4 if pays else CompressionType.NONE
        try:
            super()._Writer__finalize_chunk()
        finally:
            self._Writer__compression = CompressionType.LZ4


def _pack_chunk_indexes(writer: Writer) -> None:
    # The attribute is private to mcap's Writer; a version without it keeps its own list.
    attr = "_Writer__chunk_indices"
    if isinstance(getattr(writer, attr, None), list) and not getattr(writer, attr):
        setattr(writer, attr, _PackedChunkIndexes())
    else:
        log.debug("mcap %s: chunk indexes not packed (the writer changed)", _pkg.version("mcap"))


class McapRecorder:
    """Writes messages to an MCAP file. Thread-safe; ``close()`` (or ``with``) writes the summary.

    ``write(key, msg, log_time_ns)`` records a decoded message, ``write_payload(key, payload,
    log_time_ns)`` a wire payload as received. A write that fails (disk full, ...) raises
    :class:`RecordingError` saying what the file still holds; so does every later write.
    ``encoding`` (one of :data:`ENCODINGS`) is how the types with a Foxglove form are written,
    ``compression`` (one of :data:`COMPRESSIONS`) how chunks are compressed."""

    def __init__(self, path: str | os.PathLike, metadata: dict[str, Any] | None = None,
                 flush_period_s: float = 1.0, chunk_size: int = 1 << 20, encoding: str = "protobuf",
                 compression: str = "lz4"):
        if flush_period_s <= 0:
            raise ValueError("flush_period_s must be positive")
        if encoding not in ENCODINGS:
            raise ValueError(f"recording encoding {encoding!r} is not one of {', '.join(ENCODINGS)}")
        if compression not in COMPRESSIONS:
            raise ValueError(f"recording compression {compression!r} is not one of {', '.join(COMPRESSIONS)}")
        self.path, self.flush_period_s, self.encoding = str(path), flush_period_s, encoding
        self.count = self.skipped = self.invalid = 0
        self.counts: dict[str, int] = {}
        self._flushed, self._flushed_until, self._last_log_time = 0, None, None
        self._channels: dict[tuple[str, str, str], int] = {}
        self._schemas: dict[tuple[str, str], int] = {}
        self._warned: set[tuple[str, str]] = set()
        self._lock = threading.Lock()
        self._error: str | None = None
        self._closed = self._dirty = False
        try:
            self._file = open(self.path, "wb")
        except OSError as e:
            raise RecordingError(f"cannot create recording {self.path}: {e.strerror or e}") from None
        self._writer = _ChunkWriter(self._file, chunk_size, COMPRESSIONS[compression])
        _pack_chunk_indexes(self._writer)
        try:
            with self._lock, self._guard():
                self._writer.start(library=_library())
                if metadata:
                    self._writer.add_metadata("sojourn", _strings(metadata))
                self._writer.flush()  # a recorder killed at once still leaves a readable file
        except RecordingError:
            self._close_file()
            raise
        self._stop = threading.Event()
        # A timer thread, not the caller, flushes: a topic that goes quiet must still reach the
        # disk within flush_period_s, and it keeps doing so when the caller's clock is sim time.
        self._flusher = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
        self._flusher.start()

    def write(self, key: str, msg: Message, log_time_ns: int | None = None) -> None:
        log_time = time.time_ns() if log_time_ns is None else int(log_time_ns)
        stamp = getattr(getattr(msg, "header", None), "stamp", 0)
        self._add_message(key, msg, log_time, stamp if isinstance(stamp, int) and stamp > 0 else log_time)

    def _add_message(self, key: str, msg: Message, log_time: int, publish_time: int) -> None:
        codec_ = record_codec(msg.__type_name__, self.encoding)
        schema_name, schema, data = codec_.to_record(msg)
        self._add(key, msg.__type_name__, codec_.ENCODING, schema_name, codec_.SCHEMA_ENCODING, schema,
                  data, log_time, publish_time)

    def add_metadata(self, name: str, metadata: dict[str, Any]) -> None:
        """A metadata record (name, string map), as ``sojourn info`` shows them."""
        with self._lock, self._guard():
            self._writer.add_metadata(name, _strings(metadata))

    def write_payload(self, key: str, payload: bytes, log_time_ns: int | None = None) -> bool:
        """Record a wire payload; False (and a warning once per key) if it is no sojourn message."""
        try:
            type_name = codec.peek_type(payload)
        except codec.DecodeError as e:
            self.skipped += 1
            self._warn_once(key, "skip", "not recording %s: %s", key, e)
            return False
        try:
            message_type(type_name)
        except KeyError:  # a third-party type this process has not imported: keep the bytes
            return self._raw(key, type_name, payload, log_time_ns)
        try:
            msg = codec.decode(payload)
        except codec.DecodeError as e:
            self.invalid += 1
            self._warn_once(key, "invalid", "recording invalid %s payloads on %s as raw bytes: %s", type_name, key, e)
            return self._raw(key, type_name, payload, log_time_ns)
        self.write(key, msg, log_time_ns)
        return True

    def _raw(self, key: str, type_name: str, payload: bytes, log_time_ns: int | None) -> bool:
        log_time = time.time_ns() if log_time_ns is None else int(log_time_ns)
        # Schema encoding "" is MCAP's "no schema"; its name still tells the type.
        self._add(key, type_name, RAW_ENCODING, type_name, "", b"", bytes(payload), log_time, log_time)
        return True

    def _add(self, key: str, type_name: str, encoding: str, schema_name: str, schema_encoding: str,
             schema: bytes, data: bytes, log_time: int, publish_time: int) -> None:
        with self._lock:
            if self._closed or self._error:
                raise RecordingError(self._error or f"recording {self.path} is closed")
            with self._guard():
                channel = self._channels.get((key, type_name, encoding))
                if channel is None:
                    schema_id = self._schemas.get((schema_name, schema_encoding))
                    if schema_id is None:
                        schema_id = self._writer.register_schema(schema_name, schema_encoding, schema)
                        self._schemas[(schema_name, schema_encoding)] = schema_id
                    channel = self._writer.register_channel(key, encoding, schema_id, {TYPE_KEY: type_name})
                    self._channels[(key, type_name, encoding)] = channel
                self._writer.add_message(channel, log_time, data, publish_time)
            self.count += 1
            self.counts[key] = self.counts.get(key, 0) + 1
            self._dirty, self._last_log_time = True, log_time

    def flush(self) -> None:
        """Close the current chunk and hand everything to the OS (survives a killed process)."""
        with self._lock:
            if self._dirty and not self._closed and not self._error:
                with self._guard():
                    self._writer.flush()
                self._flushed, self._flushed_until, self._dirty = self.count, self._last_log_time, False

    def _flush_loop(self) -> None:
        while not self._stop.wait(self.flush_period_s):
            try:
                self.flush()
            except RecordingError as e:
                log.error("%s", e)
                return

    @contextmanager
    def _guard(self) -> Iterator[None]:
        try:
            yield
        except OSError as e:
            until = (f", up to log time {self._flushed_until / 1e9:.3f} s" if self._flushed_until else "")
            self._error = (f"writing recording {self.path} failed: {e.strerror or e}. The file keeps at least the "
                           f"{self._flushed} messages flushed before{until} (read_messages reads them; the file "
                           f"has no summary); {self.count - self._flushed} later messages and any new ones are lost")
            raise RecordingError(self._error) from None

    def _warn_once(self, key: str, what: str, fmt: str, *args: Any) -> None:
        if (key, what) not in self._warned:
            self._warned.add((key, what))
            log.warning(fmt, *args)

    def close(self) -> None:
        """Write the summary and footer and close the file (after a write error: just close it)."""
        self._stop.set()
        if self._flusher is not threading.current_thread():
            self._flusher.join()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                if self._error is None:
                    with self._guard():
                        self._writer.finish()
            finally:
                self._close_file()

    def _close_file(self) -> None:
        try:
            self._file.close()
        except OSError:
            pass  # a write error, if any, was reported already

    def stats(self) -> dict[str, Any]:
        return {"path": self.path, "messages": self.count, "by_key": dict(self.counts),
                "skipped": self.skipped, "invalid": self.invalid}

    def __enter__(self) -> "McapRecorder":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class StaticCatchUp:
    """Zenoh keeps no latched messages, so static transforms sent before the recorder
    subscribed would be missing (and Foxglove could not place the sensors). The TF broadcasters
    serve their statics on ``<ns>/@tf_static/<node>``; ``poll`` asks them and records what is new
    as a TFMessage on ``<ns>/tf_static``. Call it now and then: nodes may start after the recorder."""

    def __init__(self, session: zenoh.Session, keyexprs: Iterable[str]):
        self.session, self._last = session, {}
        exprs = [zenoh.KeyExpr(k) for k in keyexprs]
        namespaces = {str(k).split("/")[0] for k in exprs}
        self.namespaces = sorted(ns for ns in namespaces if "*" not in ns and "$" not in ns and "@" not in ns
                                 and any(e.intersects(zenoh.KeyExpr(f"{ns}/{TF_STATIC_KEY}")) for e in exprs))

    def poll(self, recorder: McapRecorder, now_ns: int) -> int:
        new = 0
        for ns in self.namespaces:
            for reply in self.session.get(f"{ns}/@tf_static/*", target=zenoh.QueryTarget.ALL, timeout=1.0):
                if reply.ok is None:
                    continue
                source, payload = str(reply.ok.key_expr), reply.ok.payload.to_bytes()
                if self._last.get(source) != payload:
                    self._last[source] = payload
                    new += recorder.write_payload(f"{ns}/{TF_STATIC_KEY}", payload, now_ns)
        return new


def record(session_or_endpoint: zenoh.Session | str | None, keyexprs: list[str], path: str | os.PathLike,
           duration_s: float | None = None, stop_event: threading.Event | None = None, *,
           metadata: dict[str, Any] | None = None, flush_period_s: float = 1.0, queue_depth: int = 10_000,
           now: Callable[[], int] = time.time_ns, encoding: str = "protobuf", compression: str = "lz4"
           ) -> dict[str, Any]:
    """Record full key expressions until ``duration_s`` passes, ``stop_event`` is set, or (in the
    main thread) SIGINT/SIGTERM; the file is finished in every case. ``now`` gives log times."""
    own = not isinstance(session_or_endpoint, zenoh.Session)
    session = bus.open_peer(session_or_endpoint) if own else session_or_endpoint
    stop = stop_event or Flag()
    # Zenoh's threads only queue the payload; decoding and writing happen on this thread.
    pending: queue.Queue = queue.Queue(maxsize=queue_depth)
    dropped = 0

    def on_sample(sample: zenoh.Sample) -> None:
        nonlocal dropped
        try:
            pending.put_nowait((str(sample.key_expr), sample.payload.to_bytes(), now()))
        except queue.Full:
            dropped += 1

    restore_signals = stop_on_signals(stop)
    subs = []
    try:
        rec = McapRecorder(path, {"keyexprs": " ".join(keyexprs), **(metadata or {})}, flush_period_s,
                           encoding=encoding, compression=compression)
        try:
            subs = [session.declare_subscriber(k, on_sample) for k in keyexprs]
            statics, next_poll = StaticCatchUp(session, keyexprs), 0.0
            deadline = None if duration_s is None else time.monotonic() + duration_s
            while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
                if time.monotonic() >= next_poll:
                    statics.poll(rec, now())
                    next_poll = time.monotonic() + 2.0
                try:
                    rec.write_payload(*pending.get(timeout=0.1))
                except queue.Empty:
                    pass
            for sub in subs:
                sub.undeclare()
            subs = []
            while not pending.empty():
                rec.write_payload(*pending.get_nowait())
        finally:
            for sub in subs:
                sub.undeclare()
            rec.close()
    finally:
        restore_signals()
        if own:
            session.close()
    return {**rec.stats(), "dropped": dropped}


# -- reading -----------------------------------------------------------------------------------

class _Records:
    """The messages of an MCAP file in file order, read sequentially, so that a file without
    footer (recorder killed) yields everything up to its last complete chunk, then stops with
    a warning. Channels, schemas and metadata are collected on the way."""

    def __init__(self, path: str | os.PathLike):
        self.path = str(path)
        self.truncated = False
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.count = 0

    def __iter__(self) -> Iterator[tuple[Channel, McapMessage]]:
        try:
            f = open(self.path, "rb")
        except OSError as e:
            raise RecordingError(f"cannot read recording {self.path}: {e.strerror or e}") from None
        with f:
            head = f.read(len(_MAGIC))
            if head != _MAGIC:
                if not _MAGIC.startswith(head):
                    raise RecordingError(f"{self.path} is not an MCAP file")
                self._torn("it stops inside the file header")
                return
            f.seek(0)
            # Each chunk's CRC is checked (a torn chunk must fail rather than yield damaged
            # messages); the running CRC of the whole data section is not (it costs a second pass
            # over every byte, and a torn file never reaches the record that holds it).
            records = iter(StreamReader(f, emit_chunks=True).records)
            while True:
                try:
                    record = next(records)
                    inner = _chunk_records(record) if isinstance(record, Chunk) else [record]
                except StopIteration:
                    return
                except _TORN as e:
                    self._torn(f"{type(e).__name__}: {e}" if str(e) else type(e).__name__)
                    return
                for record in inner:
                    if isinstance(record, McapMessage):
                        self.count += 1
                        yield self.channels[record.channel_id], record
                    elif isinstance(record, Channel):
                        self.channels[record.id] = record
                    elif isinstance(record, Schema):
                        self.schemas[record.id] = record
                    elif isinstance(record, Metadata):
                        self.metadata[record.name] = dict(record.metadata)

    def _torn(self, why: str) -> None:
        self.truncated = True
        log.warning("%s ends without a footer (%s), as when the recorder is killed; read its %d messages "
                    "up to the last complete chunk", self.path, why, self.count)


def _chunk_records(chunk: Chunk) -> list:
    """A chunk's schemas, channels and messages, its CRC checked. mcap's own ``breakup_chunk``
    does the same with zlib's CRC-32, a third of the time of reading a depth cloud's chunk;
    zlib-ng's (the same checksum, SIMD) takes a quarter of that."""
    if chunk.compression == "lz4":
        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise McapError(f"chunk compression {chunk.compression!r} is not one this reader knows")
    if chunk.uncompressed_crc != 0 and zlib_ng.crc32(data) != chunk.uncompressed_crc:
        raise McapError(f"chunk at log time {chunk.message_start_time} fails its CRC (damaged)")
    # Messages are parsed here rather than by mcap's Message.read: their data is a view into the
    # chunk, not a copy (a megabyte image's read is mostly such copies).
    view, records, at = memoryview(data), [], 0
    while at < len(data):
        opcode, length = _RECORD_HEAD.unpack_from(view, at)
        at += _RECORD_HEAD.size
        if at + length > len(data):
            raise McapError(f"chunk at log time {chunk.message_start_time} has a record past its end")
        if opcode == Opcode.MESSAGE:
            channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(view, at)
            records.append(McapMessage(channel_id=channel_id, sequence=sequence, log_time=log_time,
                                       publish_time=publish_time, data=view[at + _MESSAGE_HEAD.size:at + length]))
        elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
            cls = Channel if opcode == Opcode.CHANNEL else Schema
            records.append(cls.read(ReadDataStream(io.BytesIO(view[at:at + length]))))
        at += length   # other record types chunks may hold are not used here
    return records


_RECORD_HEAD = struct.Struct("<BQ")      # opcode, record length
_MESSAGE_HEAD = struct.Struct("<HIQQ")   # channel id, sequence, log time, publish time


def _topic_filter(topics: Iterable[str] | None) -> Callable[[str], bool]:
    if topics is None:
        return lambda key: True
    topics = list(topics)
    try:
        exprs = [zenoh.KeyExpr(t) for t in topics]
    except zenoh.ZError as e:
        raise ValueError(f"invalid topic in {topics}: {e}") from None
    cache: dict[str, bool] = {}  # one answer per key, not per message

    def wanted(key: str) -> bool:
        if key not in cache:
            cache[key] = any(e.includes(zenoh.KeyExpr(key)) for e in exprs)
        return cache[key]
    return wanted


def _decode(records: _Records, channel: Channel, data: bytes | memoryview) -> Message:
    type_name = channel.metadata.get(TYPE_KEY, "")
    codec_ = _CODECS.get(channel.message_encoding)
    if codec_ is not None:
        schema = records.schemas.get(channel.schema_id)
        if codec_ is not foxglove_protobuf:   # protobuf parses a view; json.loads wants bytes
            data = bytes(data)
        return codec_.from_record(type_name, data, schema.name if schema else None)
    if channel.message_encoding == RAW_ENCODING:
        return codec.decode(data)
    raise ValueError(f"message encoding {channel.message_encoding!r} is not one sojourn writes")


_UNDECODABLE = (ValueError, KeyError, TypeError, IndexError)  # DecodeError, ValidationError, bad JSON ...


def read_messages(path: str | os.PathLike, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, Message]]:
    """``(key, sojourn type, log_time_ns, message)`` for each message in file order, optionally
    only on keys that ``topics`` (key expressions) include. A message that cannot be decoded (a
    type this process does not know) is skipped with a warning once per channel."""
    wanted, failed = _topic_filter(topics), set()
    records = _Records(path)
    for channel, message in records:
        if not wanted(channel.topic):
            continue
        try:
            msg = _decode(records, channel, message.data)
        except _UNDECODABLE as e:
            if channel.id not in failed:
                failed.add(channel.id)
                log.warning("skipping messages on %s (%s) that cannot be decoded: %s",
                            channel.topic, channel.metadata.get(TYPE_KEY, "no sojourn type"), e)
            continue
        yield channel.topic, channel.metadata.get(TYPE_KEY, ""), message.log_time, msg


def convert(src: str | os.PathLike, dst: str | os.PathLike, encoding: str = "protobuf",
            compression: str = "lz4") -> dict[str, Any]:
    """Write ``src``'s messages to ``dst`` with the Foxglove forms in ``encoding`` (an old JSON
    recording made fast to read, or a protobuf one made JSON). Log and publish times, channels'
    keys and types and the file's metadata are kept; raw payloads are copied as they are; a
    message that cannot be decoded is kept as it was written (counted as ``copied``)."""
    if Path(src).resolve() == Path(dst).resolve():
        raise ValueError(f"cannot convert {src} onto itself")
    records = _Records(src)
    counts = {"converted": 0, "copied": 0}
    with McapRecorder(dst, None, encoding=encoding, compression=compression) as rec:
        for channel, message in records:
            type_name = channel.metadata.get(TYPE_KEY, "")
            try:
                msg = None if channel.message_encoding == RAW_ENCODING else _decode(records, channel, message.data)
            except _UNDECODABLE:
                msg = None
            if msg is None:   # raw, or a type this process cannot rebuild: the bytes as they were
                schema = records.schemas.get(channel.schema_id)
                rec._add(channel.topic, type_name, channel.message_encoding, schema.name if schema else type_name,
                         schema.encoding if schema else "", schema.data if schema else b"", bytes(message.data),
                         message.log_time, message.publish_time)
                counts["copied"] += 1
            else:
                rec._add_message(channel.topic, msg, message.log_time, message.publish_time)
                counts["converted"] += 1
        for name, meta in records.metadata.items():
            rec.add_metadata(name, meta)
    return {**counts, "truncated": records.truncated, "path": str(dst)}


def summarize(path: str | os.PathLike) -> dict[str, Any]:
    """Start, end, duration and per-channel counts; from the summary section when the file was
    finished, else by reading it through (``truncated`` says which)."""
    path = str(path)
    try:
        size = os.path.getsize(path)
    except OSError as e:
        raise RecordingError(f"cannot read recording {path}: {e.strerror or e}") from None
    channels, schemas, counts, meta = {}, {}, {}, {}
    start = end = None
    truncated = False
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise McapError("no summary section")
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        channels, schemas, stats = summary.channels, summary.schemas, summary.statistics
        counts = dict(stats.channel_message_counts)
        if stats.message_count:
            start, end = stats.message_start_time, stats.message_end_time
    except _TORN + (OSError,):
        records = _Records(path)
        for channel, message in records:
            counts[channel.id] = counts.get(channel.id, 0) + 1
            start = message.log_time if start is None else min(start, message.log_time)
            end = message.log_time if end is None else max(end, message.log_time)
        channels, schemas, meta, truncated = records.channels, records.schemas, records.metadata, records.truncated
    duration = (end - start) / 1e9 if start is not None else 0.0
    out = []
    for cid, ch in sorted(channels.items()):
        n = counts.get(cid, 0)
        schema = schemas.get(ch.schema_id)
        out.append({"topic": ch.topic, "type": ch.metadata.get(TYPE_KEY, ""), "schema": schema.name if schema else "",
                    "encoding": ch.message_encoding, "count": n, "frequency_hz": n / duration if duration > 0 else 0.0})
    return {"path": path, "size_bytes": size, "truncated": truncated, "start_ns": start, "end_ns": end,
            "duration_s": duration, "message_count": sum(counts.values()), "channels": out, "metadata": meta}


def format_info(summary: dict[str, Any]) -> str:
    """The summary as ``ros2 bag info`` prints one."""
    def stamp(ns: int | None) -> str:
        if ns is None:
            return "-"
        sec, nsec = divmod(ns, 1_000_000_000)
        return f"{time.strftime('%b %d %Y %H:%M:%S', time.localtime(sec))}.{nsec // 1_000_000:03d} ({sec}.{nsec:09d})"

    def size(n: float) -> str:
        for unit in ("B", "KiB", "MiB", "GiB"):
            if n < 1024 or unit == "GiB":
                return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
            n /= 1024
        return ""

    lines = [
        f"Files:             {Path(summary['path']).name}",
        f"Bag size:          {size(summary['size_bytes'])}",
        "Storage id:        mcap",
        f"Duration:          {summary['duration_s']:.3f}s",
        f"Start:             {stamp(summary['start_ns'])}",
        f"End:               {stamp(summary['end_ns'])}",
        f"Messages:          {summary['message_count']}",
    ]
    if summary["truncated"]:
        lines.append("Truncated:         yes: no footer (recorder killed?); counted up to the last complete chunk")
    topics = [f"Topic: {c['topic']} | Type: {c['type'] or '?'} | Count: {c['count']} | "
              f"Frequency: {c['frequency_hz']:.2f} Hz | Schema: {c['schema'] or '-'} | Serialization Format: {c['encoding']}"
              for c in summary["channels"]]
    lines.append("Topic information: " + ("\n" + " " * 19).join(topics or ["(none)"]))
    return "\n".join(lines)


# -- replay ------------------------------------------------------------------------------------

def _parse_remap(remap: dict[str, str] | str | None) -> list[tuple[str, str]]:
    if remap is None:
        return []
    if isinstance(remap, str):  # "OLD=NEW[,OLD2=NEW2]", as the command line gives it
        try:
            remap = dict(part.split("=", 1) for part in remap.split(",") if part)
        except ValueError:
            raise ValueError(f"namespace remap {remap!r} is not OLD=NEW") from None
    return sorted(((o.strip("/"), n.strip("/")) for o, n in remap.items()), key=lambda p: -len(p[0]))


def _remap(key: str, remap: list[tuple[str, str]]) -> str:
    for old, new in remap:
        if key == old or key.startswith(old + "/"):
            return new + key[len(old):]
    return key


def replay(path: str | os.PathLike, session: zenoh.Session, namespace_remap: dict[str, str] | str | None = None,
           rate: float = 1.0, fast: bool = False, topics: Iterable[str] | None = None, loop: bool = False,
           clock_key: str | None = None, clock: bool = True, stop_event: threading.Event | None = None
           ) -> dict[str, Any]:
    """Republish a recording on its keys (``namespace_remap`` {old: new} swaps the first key
    chunks), paced by log time / ``rate`` or as fast as possible, and drive the run's clock:
    before each message ``Clock(log_time)`` goes to ``clock_key`` (default ``<namespace>/clock``
    of each namespace replayed), unless the recording has a Clock channel of its own, which is
    then replayed as is. Stops at the end (or never, with ``loop``), on ``stop_event`` or on
    SIGINT/SIGTERM in the main thread. Returns counts."""
    from sojourn.schemas import Clock

    if rate <= 0:
        raise ValueError("rate must be positive")
    remap, wanted = _parse_remap(namespace_remap), _topic_filter(topics)
    channels = [c for c in summarize(path)["channels"] if wanted(c["topic"])]
    synth = clock and not any(c["type"] == CLOCK_TYPE for c in channels)
    clock_keys = [clock_key] if clock_key else sorted(
        {f"{_remap(c['topic'], remap).split('/')[0]}/{CLOCK_KEY}" for c in channels})
    publishers: dict[str, zenoh.Publisher] = {}

    def put(key: str, payload: bytes) -> None:
        pub = publishers.get(key)
        if pub is None:  # BLOCK: a fast replay waits for the network rather than dropping
            pub = publishers[key] = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        pub.put(payload)

    counts = {"messages": 0, "clock": 0, "skipped": 0, "loops": 0}
    failed: set[int] = set()
    stop = stop_event or Flag()
    restore_signals = stop_on_signals(stop)
    try:
        while not stop.is_set():
            records, t0, last_clock = _Records(path), None, None
            for channel, message in records:
                if not wanted(channel.topic):
                    continue
                if t0 is None:
                    t0 = (time.monotonic(), message.log_time)
                elif not fast:
                    delay = t0[0] + (message.log_time - t0[1]) / 1e9 / rate - time.monotonic()
                    if delay > 0 and stop.wait(delay):
                        break
                if stop.is_set():
                    break
                if channel.message_encoding == RAW_ENCODING:
                    payload = bytes(message.data)
                else:
                    try:
                        payload = codec.encode(_decode(records, channel, message.data))
                    except _UNDECODABLE as e:
                        counts["skipped"] += 1
                        if channel.id not in failed:
                            failed.add(channel.id)
                            log.warning("not replaying %s: cannot decode: %s", channel.topic, e)
                        continue
                if synth and (last_clock is None or abs(message.log_time - last_clock) >= 1_000_000):
                    for key in clock_keys:
                        put(key, codec.encode(Clock(clock=message.log_time)))
                    counts["clock"] += 1
                    last_clock = message.log_time
                put(_remap(channel.topic, remap), payload)
                counts["messages"] += 1
            else:
                counts["loops"] += 1
            if not loop or t0 is None:
                break
    finally:
        restore_signals()
        for pub in publishers.values():
            pub.undeclare()
    return counts
