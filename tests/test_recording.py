import errno
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
import uuid

import numpy as np
import pytest
from mcap.reader import make_reader

from conftest import sojourn
from helpers_recording import samples, scan, wait_matched, wait_until
from test_foxglove_protobuf import official_class
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from sojourn.core import bus, codec
from sojourn.core.message import _REGISTRY, Message
from sojourn.core.node import NodeRuntime
from sojourn.core.recording import (
    LZ4_MIN_SAVING, McapRecorder, RecordingError, convert, format_info, read_messages, record, replay, summarize,
)
from sojourn.core.tf import TfBroadcaster, to_msg
from sojourn.core.transforms import RigidTransform
from sojourn.plugins.recorder import Recorder
from sojourn.schemas import Clock, Odometry, Vector3

SAMPLES = samples()
T = 1_000_000_000_000  # log times of the synthetic recordings


class Gadget(Message):
    """A third-party type: registered only while a payload is made, as if from another package."""

    __type_name__ = "thirdparty/Gadget"
    size: float
    tags: list[str] = []


@pytest.fixture
def gadget_payload(monkeypatch):
    payload = codec.encode(Gadget(size=2.5, tags=["x"]))
    monkeypatch.delitem(_REGISTRY, Gadget.__type_name__)  # this process no longer knows the type
    return payload


@pytest.fixture(scope="module")
def endpoint():
    router, endpoints = bus.open_router(bus.BusConfig(listen=[f"tcp/127.0.0.1:{bus.free_port()}"]))
    yield endpoints[0]
    router.close()


@pytest.fixture
def peers(endpoint):
    opened = []

    def peer():
        opened.append(bus.open_peer(endpoint))
        return opened[-1]
    yield peer
    for s in opened:
        s.close()


def _pool(file_descriptor_set: bytes) -> descriptor_pool.DescriptorPool:
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set).file:
        pool.Add(f)
    return pool


def ns() -> str:
    return f"t{uuid.uuid4().hex[:8]}"


def write_samples(path, **kw) -> list[tuple[str, Message, int]]:
    """Every sample on its own key, 10 ms apart; returns what was written."""
    written = [(f"robot/{name}", msg, T + i * 10_000_000) for i, (name, msg) in enumerate(SAMPLES.items())]
    with McapRecorder(path, {"purpose": "test"}, **kw) as rec:
        for key, msg, t in written:
            rec.write(key, msg, t)
    return written


# -- writing and reading ----------------------------------------------------------------------

@pytest.mark.parametrize("encoding", ["protobuf", "json"])
def test_write_then_read_back_exactly(tmp_path, encoding):
    path = tmp_path / "all.mcap"
    written = write_samples(path, encoding=encoding)
    got = list(read_messages(path))
    assert [(k, m, t) for k, _, t, m in got] == written
    assert all(type_name == m.__type_name__ for _, type_name, _, m in got)
    only = list(read_messages(path, topics=["robot/scan$*", "robot/odom"]))
    assert [k for k, *_ in only] == ["robot/scan", "robot/scan_empty", "robot/odom"]


@pytest.mark.parametrize("encoding,schema_encoding", [("protobuf", "protobuf"), ("json", "jsonschema")])
def test_channels_are_foxglove_readable(tmp_path, encoding, schema_encoding):
    path = tmp_path / "fox.mcap"
    write_samples(path, encoding=encoding)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.chunk_count >= 1
        channels = {c.topic: c for c in summary.channels.values()}
        assert channels["robot/scan"].message_encoding == encoding
        assert channels["robot/scan"].metadata == {"sojourn_type": "sojourn/LaserScan"}
        schema = summary.schemas[channels["robot/scan"].schema_id]
        assert (schema.name, schema.encoding) == ("foxglove.LaserScan", schema_encoding)
        # A type without a Foxglove schema is the JSON of its model in either encoding.
        assert channels["robot/joint_state"].message_encoding == "json"
        assert summary.schemas[channels["robot/joint_state"].schema_id].name == "sojourn/JointState"
        # Odometry and PoseStamped share one foxglove.PoseInFrame schema record.
        assert channels["robot/odom"].schema_id == channels["robot/pose"].schema_id
        assert {m.name: m.metadata for m in reader.iter_metadata()} == {"sojourn": {"purpose": "test"}}
        for _, channel, message in reader.iter_messages(topics=["robot/scan", "robot/clock"]):
            if channel.topic == "robot/scan":  # publish_time is the header stamp
                assert message.publish_time == SAMPLES["scan"].header.stamp
                if encoding == "json":
                    assert json.loads(message.data)["start_angle"] == -1.5
                else:   # the official schema, as Foxglove holds it, reads it
                    assert official_class("foxglove.LaserScan").FromString(message.data).start_angle == -1.5
            else:  # no header: publish_time = log_time
                assert message.publish_time == message.log_time
        # Every protobuf channel: the file's schema decodes it, and so does the official one alone.
        for schema_, channel, message in reader.iter_messages():
            if channel.message_encoding == "protobuf":
                assert schema_.encoding == "protobuf" and schema_.name.startswith("foxglove.")
                mine = message_factory.GetMessageClass(_pool(schema_.data).FindMessageTypeByName(schema_.name))
                assert mine.FromString(message.data).ListFields()
                assert official_class(schema_.name).FromString(message.data).IsInitialized()


def test_unknown_and_foreign_payloads(tmp_path, gadget_payload, caplog):
    path = tmp_path / "raw.mcap"
    with McapRecorder(path) as rec:
        assert rec.write_payload("robot/gadget", gadget_payload, T)
        assert rec.write_payload("robot/scan", codec.encode(scan()), T + 1)
        assert not rec.write_payload("robot/text", b"not a sojourn message", T + 2)
    assert (rec.count, rec.skipped) == (2, 1)
    info = {c["topic"]: c for c in summarize(path)["channels"]}
    assert info["robot/gadget"]["encoding"] == "sojourn" and info["robot/gadget"]["schema"] == "thirdparty/Gadget"
    assert info["robot/gadget"]["type"] == "thirdparty/Gadget" and "robot/text" not in info
    with caplog.at_level(logging.WARNING, "sojourn.recording"):
        got = list(read_messages(path))  # the unknown type cannot become a Message here: skipped
    assert [k for k, *_ in got] == ["robot/scan"] and "thirdparty/Gadget" in caplog.text
    with open(path, "rb") as f:  # the raw bytes are all there
        assert [m.data for _, c, m in make_reader(f).iter_messages(topics=["robot/gadget"])] == [gadget_payload]
    _REGISTRY[Gadget.__type_name__] = Gadget  # once the type is known again, it decodes
    assert [m for k, _, _, m in read_messages(path) if k == "robot/gadget"] == [Gadget(size=2.5, tags=["x"])]


def test_convert_between_encodings_keeps_everything(tmp_path, gadget_payload):
    src = tmp_path / "old.mcap"
    written = write_samples(src, encoding="json")
    with McapRecorder(tmp_path / "raw.mcap") as rec:   # and a raw payload of a type no one here knows
        rec.write_payload("robot/gadget", gadget_payload, T + 10**9)
    fast, back = tmp_path / "fast.mcap", tmp_path / "back.mcap"
    assert convert(src, fast, "protobuf") == {"converted": len(written), "copied": 0, "truncated": False,
                                              "path": str(fast)}
    convert(fast, back, "json")
    for path in (fast, back):
        assert [(k, m, t) for k, _, t, m in read_messages(path)] == written
    with open(fast, "rb") as f:
        summary = make_reader(f).get_summary()
        assert {c.topic: c.message_encoding for c in summary.channels.values()}["robot/scan"] == "protobuf"
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
        assert meta == {"sojourn": {"purpose": "test"}}
    with open(src, "rb") as f, open(back, "rb") as g:   # publish times too
        assert [m.publish_time for *_, m in make_reader(f).iter_messages()] == \
               [m.publish_time for *_, m in make_reader(g).iter_messages()]
    assert convert(tmp_path / "raw.mcap", tmp_path / "raw2.mcap")["copied"] == 1
    with open(tmp_path / "raw2.mcap", "rb") as f:
        assert [m.data for *_, m in make_reader(f).iter_messages()] == [gadget_payload]
    with pytest.raises(ValueError, match="onto itself"):
        convert(src, src)
    with pytest.raises(ValueError, match="not one of"):
        McapRecorder(tmp_path / "x.mcap", encoding="cbor")


def test_sojourn_convert_and_info_on_the_command_line(tmp_path):
    src, dst = tmp_path / "old.mcap", tmp_path / "new.mcap"
    written = write_samples(src, encoding="json", compression="zstd")
    out = sojourn("convert", str(src), "-o", str(dst), "--compression", "zstd")
    assert out.returncode == 0 and f"{len(written)} messages converted" in out.stdout
    info = sojourn("info", str(dst)).stdout
    assert "Topic: robot/scan | Type: sojourn/LaserScan" in info and "Serialization Format: protobuf" in info
    assert [(k, m, t) for k, _, t, m in read_messages(dst)] == written
    bad = sojourn("convert", str(tmp_path / "none.mcap"), "-o", str(dst))
    assert bad.returncode != 0 and "no such file" in bad.stdout


def test_summary_and_info(tmp_path):
    path = tmp_path / "info.mcap"
    written = write_samples(path)
    s = summarize(path)
    assert s["truncated"] is False and s["message_count"] == len(written)
    assert (s["start_ns"], s["end_ns"]) == (written[0][2], written[-1][2])
    assert s["duration_s"] == pytest.approx((len(written) - 1) * 0.01)
    scan_ch = next(c for c in s["channels"] if c["topic"] == "robot/scan")
    assert scan_ch == {"topic": "robot/scan", "type": "sojourn/LaserScan", "schema": "foxglove.LaserScan",
                       "encoding": "protobuf", "count": 1, "frequency_hz": pytest.approx(1 / s["duration_s"])}
    assert s["metadata"] == {"sojourn": {"purpose": "test"}}
    text = format_info(s)
    assert "Files:             info.mcap" in text and f"Messages:          {len(written)}" in text
    assert "Storage id:        mcap" in text and "(1000.000000000)" in text and "Truncated" not in text
    assert "Topic: robot/scan | Type: sojourn/LaserScan | Count: 1 |" in text
    assert text.count("Topic: ") == len(written)


def test_chunk_indexes_are_kept_packed_and_written_whole(tmp_path):
    """An hour flushed every second is thousands of chunks: their indexes must cost bytes, not
    objects, and the summary must still index every chunk exactly."""
    import tracemalloc
    from mcap.writer import Writer
    path = tmp_path / "many.mcap"
    keys = [f"robot/topic{i}" for i in range(20)]
    n_chunks, t = 1500, T
    tracemalloc.start()
    try:
        with McapRecorder(path, flush_period_s=3600) as rec:
            for k in range(n_chunks):
                for key in keys:
                    t += 1000
                    rec.write(key, Clock(clock=t), t)
                if k == 100:
                    base = tracemalloc.get_traced_memory()[0]
                rec.flush()
            per_chunk = (tracemalloc.get_traced_memory()[0] - base) / (n_chunks - 101)
    finally:
        tracemalloc.stop()
    assert per_chunk < 600, per_chunk  # unpacked: ~1600 bytes per chunk with 20 channels
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.chunk_count == n_chunks == len(summary.chunk_indexes)
        assert all(len(ci.message_index_offsets) == len(keys) for ci in summary.chunk_indexes)
        starts = [ci.message_start_time for ci in summary.chunk_indexes]
        assert starts == sorted(starts) and starts[0] == T + 1000
        # Reading through the index (not the stream) finds every message of one key.
        got = [m.log_time for _, _, m in reader.iter_messages(topics=["robot/topic7"])]
        assert len(got) == n_chunks and got[0] == T + 8000
    assert isinstance(Writer(open(os.devnull, "wb")).__dict__.get("_Writer__chunk_indices"), list), \
        "mcap's Writer no longer keeps its chunk indexes where the recorder packs them"


def test_truncated_file_reads_to_last_chunk(tmp_path, caplog):
    path = tmp_path / "full.mcap"
    with McapRecorder(path, chunk_size=2_000) as rec:  # small chunks: many of them
        for i in range(60):
            rec.write("robot/scan", scan(i), T + i * 100_000_000)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    counts = []
    for size in (len(data) // 3, len(data) // 2, len(data) - 100, 5, 0):
        cut.write_bytes(data[:size])
        with caplog.at_level(logging.WARNING, "sojourn.recording"):
            caplog.clear()
            got = list(read_messages(cut))
        assert "without a footer" in caplog.text
        assert [m for *_, m in got] == [scan(i) for i in range(len(got))]  # a prefix, intact
        s = summarize(cut)
        assert s["truncated"] and s["message_count"] == len(got)
        assert "Truncated:         yes" in format_info(s)
        counts.append(len(got))
    # Cut in the summary section (the last case with data): every chunk is there.
    assert 0 < counts[0] < counts[1] < counts[2] == 60 and counts[3:] == [0, 0]
    cut.write_bytes(b"PK\x03\x04 a zip, say")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        list(read_messages(cut))


@pytest.mark.parametrize("compression", ["lz4", "zstd", "none"])
def test_a_damaged_chunk_ends_the_read_and_nothing_damaged_comes_out(tmp_path, caplog, compression):
    # After a power loss a file can keep its length with zeros where the last data was.
    path = tmp_path / "full.mcap"
    with McapRecorder(path, chunk_size=2_000, compression=compression) as rec:
        for i in range(60):
            rec.write("robot/scan", scan(i), T + i * 100_000_000)
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    chunk = chunks[len(chunks) // 2]   # the middle chunk's record, its data zeroed half-way
    data = bytearray(path.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle:middle + 16] = bytes(16)
    path.write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING, "sojourn.recording"):
        got = list(read_messages(path))
    assert "without a footer" in caplog.text
    assert 0 < len(got) < 60 and [m for *_, m in got] == [scan(i) for i in range(len(got))]


def test_killed_recorder_leaves_a_readable_file(tmp_path):
    """SIGKILL: no footer is written, but what the periodic flush wrote is there."""
    path, snapshot = tmp_path / "killed.mcap", tmp_path / "snapshot.mcap"
    child = textwrap.dedent(f"""
        import sys, time
        from sojourn.core.recording import McapRecorder
        from sojourn.schemas import Clock
        rec = McapRecorder({str(path)!r}, flush_period_s=0.2)
        for i in range(100):
            rec.write("robot/clock", Clock(clock=i), {T} + i)
        print("burst", flush=True)
        sys.stdin.readline()          # the parent copies the file while we are idle
        i = 100
        while True:
            rec.write("robot/clock", Clock(clock=i), {T} + i)
            i += 1
            if i % 10 == 0:
                print(i, flush=True)
            time.sleep(0.002)
    """)
    proc = subprocess.Popen([sys.executable, "-c", child], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "burst"
        time.sleep(0.6)  # > 2 flush periods with no new message: the timer alone must flush
        shutil.copy(path, snapshot)
        proc.stdin.write("go\n")
        proc.stdin.flush()
        while int(proc.stdout.readline()) < 400:
            pass
        reported = 400
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(5)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert [m.clock for *_, m in read_messages(snapshot)] == list(range(100))
    clocks = [m.clock for *_, m in read_messages(path)]
    assert clocks == list(range(len(clocks)))
    # It lost at most what a flush period (0.2 s, ≤ 100 messages at this rate) holds, with slack.
    assert len(clocks) >= reported - 250, (len(clocks), reported)
    assert summarize(path)["truncated"]


def test_disk_full_is_a_clear_error(tmp_path, monkeypatch):
    if os.path.exists("/dev/full"):
        with pytest.raises(RecordingError, match="No space left on device"):
            McapRecorder("/dev/full")
    with pytest.raises(RecordingError, match="cannot create recording"):
        McapRecorder(tmp_path / "no" / "such" / "dir.mcap")

    path = tmp_path / "full.mcap"
    rec = McapRecorder(path, flush_period_s=60)
    for i in range(5):
        rec.write("robot/clock", Clock(clock=i), T + i)
    rec.flush()

    def no_space(_data):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(rec._file, "write", no_space)
    rec.write("robot/clock", Clock(clock=5), T + 5)  # buffered in the open chunk
    with pytest.raises(RecordingError) as err:
        rec.flush()
    text = str(err.value)
    assert "No space left on device" in text and "keeps at least the 5 messages" in text and "1 later messages" in text
    with pytest.raises(RecordingError, match="keeps at least the 5 messages"):
        rec.write("robot/clock", Clock(clock=6), T + 6)  # and it says so again, not a confusing follow-up
    rec.close()
    assert [m.clock for *_, m in read_messages(path)] == [0, 1, 2, 3, 4]


# -- over a live bus ---------------------------------------------------------------------------

def test_record_over_zenoh(tmp_path, endpoint, peers, gadget_payload):
    space = ns()
    path = tmp_path / "live.mcap"
    stop, result = threading.Event(), {}
    thread = threading.Thread(target=lambda: result.update(record(endpoint, [f"{space}/**"], path, stop_event=stop)))
    thread.start()
    try:
        pub_session = peers()
        sent = [("scan", scan(i)) for i in range(5)] + [(k, SAMPLES[k]) for k in ("tf", "joint_state", "log", "cloud")]
        pubs = {key: pub_session.declare_publisher(f"{space}/{key}") for key, _ in sent}
        pubs["gadget"] = pub_session.declare_publisher(f"{space}/gadget")
        for pub in pubs.values():
            wait_matched(pub)
        for key, msg in sent:
            pubs[key].put(codec.encode(msg))
        pubs["gadget"].put(gadget_payload)
        pub_session.put(f"{space}/@node/x", codec.encode(SAMPLES["clock"]))  # internal: never recorded
        time.sleep(0.3)
    finally:
        stop.set()
        thread.join(10)
    assert result["messages"] == len(sent) + 1 and result["dropped"] == 0
    got = list(read_messages(path))  # the gadget is skipped: unknown here
    assert [(k, m) for k, _, _, m in got] == [(f"{space}/{key}", msg) for key, msg in sent]
    log_times = [t for _, _, t, _ in got]
    assert log_times == sorted(log_times) and abs(log_times[0] - time.time_ns()) < 60e9
    s = summarize(path)
    assert not s["truncated"] and {c["topic"] for c in s["channels"]} == {f"{space}/{k}" for k in pubs}


def test_recorder_plugin(tmp_path, endpoint, peers):
    space = ns()
    other = peers()
    # A static transform sent before the recorder starts: it must still end up in the file.
    statics = TfBroadcaster(other, space, "scanner")
    laser = to_msg("base_link", "laser", 7, RigidTransform(np.array([0.2, 0, 0.3]), np.array([0, 0, 0, 1.0])))
    statics.send(laser, static=True)
    path = tmp_path / "out" / "plugin.mcap"
    params = Recorder.Params(output=str(path), topics=["**"], flush_period_s=0.2)
    rt = NodeRuntime(Recorder, "rec", params, namespace=space, endpoint=endpoint)
    status = []
    thread = threading.Thread(target=lambda: status.append(rt.run(install_signals=False)))
    thread.start()
    try:
        scan_pub, log_pub = other.declare_publisher(f"{space}/scan"), other.declare_publisher(f"{space}/log")
        wait_matched(scan_pub)
        for i in range(3):
            scan_pub.put(codec.encode(scan(i)))
        log_pub.put(codec.encode(SAMPLES["log"]))
        wait_until(lambda: rt._subs and rt._subs[0].received >= 4, what="the recorder to receive")
        time.sleep(0.2)
    finally:
        rt.request_stop()
        thread.join(10)
    assert status == [0]
    got = [(k, m) for k, _, _, m in read_messages(path)]
    assert [m for k, m in got if k == f"{space}/scan"] == [scan(i) for i in range(3)]
    logs = [m for k, m in got if k == f"{space}/log"]
    assert SAMPLES["log"] in logs and all(m.name != "rec" for m in logs)  # not its own records
    tf_static = [m for k, m in got if k == f"{space}/tf_static"]
    assert tf_static and tf_static[0].transforms == [laser]
    assert not any("@" in k for k, _ in got)
    assert summarize(path)["metadata"]["sojourn"]["namespace"] == space


def _listen(session, keyexpr):
    got, lock = [], threading.Lock()

    def on_sample(sample):
        with lock:
            got.append((str(sample.key_expr), sample.payload.to_bytes(), time.monotonic()))
    return got, session.declare_subscriber(keyexpr, on_sample)


def _replay_recording(path, gadget_payload=None):
    """20 scans and odometry 25 ms apart (0.5 s), and optionally a raw unknown-type payload."""
    sent = []
    with McapRecorder(path) as rec:
        for i in range(20):
            t = T + i * 25_000_000
            msg = scan(i) if i % 4 else Odometry(child_frame_id=f"b{i}", twist={"twist": {"linear": Vector3(x=i)}})
            key = "src/scan" if i % 4 else "src/odom"
            rec.write(key, msg, t)
            sent.append((key, msg, t))
        if gadget_payload is not None:
            rec.write_payload("src/gadget", gadget_payload, T + 20 * 25_000_000)
    return sent


def _linked(replayer, key):
    """Until the replayer's session knows the listener's subscription (else the first puts vanish)."""
    probe = replayer.declare_publisher(key)
    wait_matched(probe)
    probe.undeclare()


def test_replay_paced_remapped_with_clock(tmp_path, peers, gadget_payload):
    path = tmp_path / "play.mcap"
    sent = _replay_recording(path, gadget_payload)
    replayer, listener = peers(), peers()
    got, sub = _listen(listener, "dst/**")
    _linked(replayer, "dst/clock")
    start = time.monotonic()
    counts = replay(path, replayer, namespace_remap={"src": "dst"}, rate=2.0)
    elapsed = time.monotonic() - start
    time.sleep(0.2)
    sub.undeclare()
    assert counts["messages"] == 21 and counts["skipped"] == 0 and counts["loops"] == 1
    assert 0.2 <= elapsed < 1.5  # 0.5 s recorded at 2×
    data = [(k, p) for k, p, _ in got if k != "dst/clock"]
    assert [(k, codec.decode(p)) for k, p in data[:-1]] == [(k.replace("src", "dst"), m) for k, m, _ in sent]
    assert data[-1] == ("dst/gadget", gadget_payload)  # raw payloads go out byte for byte
    clocks = [codec.decode(p).clock for k, p, _ in got if k == "dst/clock"]
    assert len(clocks) == counts["clock"] == 21 and clocks == sorted(clocks)
    assert set(clocks) == {t for *_, t in sent} | {T + 20 * 25_000_000}
    # Paced: the last scan arrives about (0.475 s / 2) after the first.
    times = [t for k, _, t in got if k != "dst/clock"]
    assert times[-2] - times[0] >= 0.2


def test_replay_fast_topics_and_loop(tmp_path, peers):
    path = tmp_path / "fast.mcap"
    sent = _replay_recording(path)
    replayer, listener = peers(), peers()
    got, sub = _listen(listener, "src/**")
    _linked(replayer, "src/clock")
    start = time.monotonic()
    counts = replay(path, replayer, fast=True, topics=["src/odom"])
    assert time.monotonic() - start < 0.3 and counts["messages"] == 5
    wait_until(lambda: sum(k == "src/odom" for k, _, _ in got) == 5, what="the odometry")
    assert [codec.decode(p) for k, p, _ in got if k == "src/odom"] == [m for k, m, _ in sent if k == "src/odom"]

    stop = threading.Event()
    threading.Timer(0.3, stop.set).start()
    counts = replay(path, replayer, rate=10.0, topics=["src/odom"], loop=True, stop_event=stop)
    assert counts["loops"] >= 2  # 0.4 s of odometry at 10×: about 0.04 s a loop
    sub.undeclare()


def test_replay_uses_the_recorded_clock(tmp_path, peers):
    path = tmp_path / "clocked.mcap"
    with McapRecorder(path) as rec:
        for i in range(5):
            rec.write("sim/clock", Clock(clock=i * 1_000_000_000), T + i * 1_000_000)
            rec.write("sim/scan", scan(i), T + i * 1_000_000)
    replayer, listener = peers(), peers()
    got, sub = _listen(listener, "sim/**")
    _linked(replayer, "sim/clock")
    counts = replay(path, replayer, fast=True)
    wait_until(lambda: len(got) == 10, what="the replayed messages")
    sub.undeclare()
    assert counts["clock"] == 0 and counts["messages"] == 10
    assert [codec.decode(p).clock for k, p, _ in got if k == "sim/clock"] == [i * 1_000_000_000 for i in range(5)]


def test_record_stops_cleanly_on_sigterm(tmp_path, endpoint, peers):
    """`sojourn record` is stopped with Ctrl-C or SIGTERM: the file must come out finished."""
    space, path = ns(), tmp_path / "cli.mcap"
    child = (f"from sojourn.core.recording import record; "
             f"print(record({endpoint!r}, [{space + '/**'!r}], {str(path)!r})['messages'])")
    proc = subprocess.Popen([sys.executable, "-c", child], stdout=subprocess.PIPE, text=True)
    try:
        wait_until(path.exists, 15, "the recording to start")  # signal handlers are set by then
        pub = peers().declare_publisher(f"{space}/scan")
        wait_matched(pub, 10)
        for i in range(3):
            pub.put(codec.encode(scan(i)))
        time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and out.strip() == "3"
    s = summarize(path)
    assert not s["truncated"] and s["message_count"] == 3


def test_lz4_leaves_a_chunk_raw_when_compressing_it_does_not_pay(tmp_path):
    # Noise images hardly compress (camera images: lz4 saves ~16 %, and decompressing costs more
    # than reading the bytes saved); odometry's protobuf is mostly repeated fields.
    from sojourn.schemas import Header, Image
    rng = np.random.default_rng(3)
    images = [Image.from_array(rng.integers(0, 256, (120, 160), dtype=np.uint8), "mono8",
                               Header(stamp=T + i, frame_id="cam")) for i in range(6)]
    odoms = [Odometry(header=Header(stamp=T + i, frame_id="odom"), child_frame_id="base_link") for i in range(400)]
    path = tmp_path / "mixed.mcap"
    with McapRecorder(path, compression="lz4", flush_period_s=3600) as rec:
        for i, m in enumerate(images):
            rec.write("robot/image", m, T + i)
        rec.flush()                                  # a chunk of images alone
        for i, m in enumerate(odoms):
            rec.write("robot/odom", m, T + 10 + i)
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    kinds = [(c.compression, c.compressed_size / c.uncompressed_size) for c in chunks]
    assert kinds[0][0] == "" and kinds[0][1] == 1.0, kinds
    assert kinds[-1][0] == "lz4" and kinds[-1][1] < 1 - LZ4_MIN_SAVING, kinds
    back = [m for *_, m in read_messages(path)]
    assert back == images + odoms
