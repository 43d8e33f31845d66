"""Message models, the wire codec and the published JSON Schemas."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from pydantic import ValidationError

from sojourn import schemas as m
from sojourn.core import codec
from sojourn.core.message import Message, message_type, message_types
from sojourn.schemas.export import check


def samples() -> list[Message]:
    rng = np.random.default_rng(7)
    h = m.Header(stamp=1_234_567_890_123, frame_id="laser")
    return [
        m.Header(stamp=5, frame_id="x"), m.Time.from_ns(3_500_000_001), m.Clock(clock=42),
        m.Log(stamp=9, level=m.Log.WARN, name="n", msg="hello ünïcode", file="f.py", function="g", line=3),
        m.Vector3(x=1, y=2, z=3), m.Quaternion.from_yaw(0.3), m.Pose2D(x=1, y=-2, theta=0.5),
        m.Twist(linear=m.Vector3(x=0.2), angular=m.Vector3(z=0.1)),
        m.TFMessage(transforms=[m.TransformStamped(header=h, child_frame_id="c")] * 3),
        m.Odometry(header=h, child_frame_id="base_link",
                   pose=m.PoseWithCovariance(covariance=rng.random((6, 6)))),
        m.JointState(header=h, name=["a", "b"], position=[1.0, 2.0], velocity=[0.1, 0.2]),
        m.LaserScan(header=h, angle_min=-1.5, angle_max=1.5, angle_increment=3 / 999, range_min=0.15,
                    range_max=12, ranges=rng.random(1000).astype(np.float32)),
        m.PointCloud(header=h, points=rng.random((500, 3)).astype(np.float32),
                     fields={"intensity": rng.random(500).astype(np.float32), "ring": np.arange(500, dtype=np.uint16)}),
        m.Image.from_array(rng.random((36, 64)).astype(np.float32), "32FC1", h),
        m.Image.from_array(rng.integers(0, 255, (8, 10, 3), dtype=np.uint8), "rgb8", h),
        m.CameraInfo(header=h, height=360, width=640, d=np.zeros(5), k=np.eye(3), p=np.eye(3, 4)),
        m.OccupancyGrid(header=h, info=m.MapMetaData(resolution=0.05, width=4, height=3),
                        data=np.array([[-1, 0, 50, 100]] * 3, dtype=np.int8)),
        m.Path(header=h, poses=[m.PoseStamped(header=h)] * 4),
        m.PointCloud(header=h, points=np.zeros((0, 3), np.float32)),      # an all-sky frame: no points
    ]


@pytest.mark.parametrize("msg", samples(), ids=lambda x: type(x).__name__)
def test_codec_round_trip_is_exact(msg):
    back = codec.decode(codec.encode(msg))
    assert type(back) is type(msg) and back == msg
    assert codec.decode(codec.encode(msg), type(msg)) == msg


def test_every_type_has_a_stable_registered_name():
    types = message_types()
    for name, cls in types.items():
        assert cls.__type_name__ == name and message_type(name) is cls
    assert {"sojourn/LaserScan", "sojourn/PointCloud", "sojourn/Odometry", "sojourn/TFMessage"} <= set(types)


def test_arrays_are_checked_for_dtype_and_shape():
    base = dict(angle_min=0, angle_max=1, angle_increment=0.5, range_min=0, range_max=5)
    assert m.LaserScan(**base, ranges=[1, 2, 3]).ranges.dtype == np.float32  # lists are converted
    assert m.LaserScan(**base, ranges=np.ones(3)).ranges.dtype == np.float32  # float64 -> float32 is fine
    with pytest.raises(ValidationError, match="shape"):
        m.LaserScan(**base, ranges=np.ones((3, 2)))
    with pytest.raises(ValidationError, match="dtype"):
        m.LaserScan(**base, ranges=np.array(["a", "b"]))
    with pytest.raises(ValidationError, match="shape"):
        m.PointCloud(points=np.ones((4, 2), np.float32))
    with pytest.raises(ValidationError, match="needs uint8"):
        m.Image.from_array(np.ones((4, 4), np.float32), "mono8")
    with pytest.raises(ValidationError, match="intensities"):
        m.LaserScan(**base, ranges=[1, 2, 3], intensities=[1])
    with pytest.raises(ValidationError):
        m.OccupancyGrid(info=m.MapMetaData(resolution=0.1, width=3, height=3), data=np.zeros((2, 3), np.int8))
    with pytest.raises(ValidationError):
        m.Header(stamp=0, frame_id="x", extra=1)  # misspelt fields are errors


def test_float_to_int_array_is_rejected():
    with pytest.raises(ValidationError, match="dtype"):
        m.OccupancyGrid(info=m.MapMetaData(resolution=0.1, width=1, height=1), data=np.array([[0.5]]))


def test_decode_rejects_corrupt_and_wrong_payloads():
    scan = samples()[11]
    good = codec.encode(scan)
    for bad in (b"", b"nonsense", good[:40], good[:-100], b"XX" + good[2:], good[:8] + b"[" + good[9:]):
        with pytest.raises(codec.DecodeError):
            codec.decode(bad)
    with pytest.raises(codec.DecodeError, match="expected sojourn/Image"):
        codec.decode(good, m.Image)


def test_split_gives_the_parts_unvalidated_and_rejects_a_torn_payload():
    cloud = samples()[12]
    name, fields, arrays = codec.split(codec.encode(cloud))
    assert name == "sojourn/PointCloud" and b'"points":{"$nd":0}' in fields
    assert len(arrays) == 3 and np.array_equal(arrays[0], cloud.points)
    assert {a.dtype for a in arrays[1:]} == {np.dtype(np.float32), np.dtype(np.uint16)}
    with pytest.raises(codec.DecodeError, match="past the end"):
        codec.split(codec.encode(cloud)[:-100])


@settings(max_examples=150, derandomize=True, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_never_escape_as_anything_but_decode_error(data):
    with pytest.raises(codec.DecodeError):
        codec.decode(b"SJ\x01\x00" + data)


@settings(max_examples=100, derandomize=True, deadline=None)
@given(st.integers(0, len(codec.encode(samples()[12])) - 1), st.integers(0, 255))
def test_flipped_byte_gives_a_message_or_decode_error(pos, value):
    payload = bytearray(codec.encode(samples()[12]))
    payload[pos] = value
    try:
        msg = codec.decode(bytes(payload))
    except codec.DecodeError:
        return
    assert isinstance(msg, Message)  # a flip inside array data is still a well-formed message


def test_large_arrays_do_not_travel_as_json_text():
    img = m.Image.from_array(np.zeros((360, 640), np.float32), "32FC1")
    payload = codec.encode(img)
    assert len(payload) < img.data.nbytes + 1024  # raw bytes plus a small header
    assert codec.decode(payload).data.base is not None  # decoded without a copy


def test_json_schemas_are_not_stale():
    from pathlib import Path
    folder = Path(__file__).resolve().parents[1] / "schemas" / "json"
    assert check(folder) == []


def test_scan_points_skip_invalid_returns():
    scan = m.LaserScan(angle_min=0, angle_max=np.pi / 2, angle_increment=np.pi / 2, range_min=0.1, range_max=5,
                       ranges=[1.0, np.nan])
    assert np.allclose(scan.points(), [[1.0, 0.0]])


def test_path_from_points_faces_along_its_segments():
    header = m.Header(stamp=5, frame_id="map")
    path = m.Path.from_points(header, [(0, 0), (1, 0), (1, 2)], end_yaw=3.0)
    assert [p.pose.position.x for p in path.poses] == [0, 1, 1] and path.header == header
    assert np.allclose([p.pose.orientation.yaw() for p in path.poses], [0, np.pi / 2, 3.0])
    assert m.Path.from_points(header, [(0, 0), (0, -1)]).poses[-1].pose.orientation.yaw() == pytest.approx(-np.pi / 2)
    assert m.Path.from_points(header, []).poses == []
    assert m.Path.from_points(header, [(2, 3)]).poses[0].pose.orientation.yaw() == 0.0
