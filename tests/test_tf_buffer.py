import math
import threading
import time

import numpy as np
import pytest

from sojourn.core.tf_buffer import (
    ConnectivityError,
    ExtrapolationError,
    TransformBuffer,
    TransformError,
    UnknownFrameError,
)
from sojourn.core.transforms import RigidTransform, quat_from_rpy

S = 1_000_000_000  # nanoseconds per second

MAP_ODOM = {1 * S: RigidTransform.from_xyz_yaw(0.0, 0.0, 0.0, 0.0), 2 * S: RigidTransform.from_xyz_yaw(2.0, 0.0, 0.0, 0.4)}
ODOM_BASE = {1 * S: RigidTransform.from_xyz_yaw(1.0, 1.0, 0.0, 0.2), 2 * S: RigidTransform.from_xyz_yaw(3.0, -1.0, 0.0, -0.6)}
BASE_LIDAR = RigidTransform([0.2, 0.0, 0.3], quat_from_rpy(0.0, 0.1, math.pi))
BASE_CAMERA = RigidTransform([0.1, 0.05, 0.5], quat_from_rpy(-math.pi / 2, 0.0, -math.pi / 2))


@pytest.fixture
def buf():
    """map -> odom -> base_link (dynamic, samples at 1 s and 2 s) -> lidar_link, camera_link (static)."""
    b = TransformBuffer()
    for stamp, tf in MAP_ODOM.items():
        b.set_transform("map", "odom", stamp, tf)
    for stamp, tf in ODOM_BASE.items():
        b.set_transform("odom", "base_link", stamp, tf)
    b.set_transform("base_link", "lidar_link", 0, BASE_LIDAR, static=True)
    b.set_transform("base_link", "camera_link", 0, BASE_CAMERA, static=True)
    return b


def test_chain_lookup_equals_manual_composition(buf):
    expected = MAP_ODOM[1 * S] @ ODOM_BASE[1 * S] @ BASE_LIDAR
    assert buf.lookup("map", "lidar_link", 1 * S).almost_equal(expected, atol=1e-12)
    expected = MAP_ODOM[2 * S] @ ODOM_BASE[2 * S] @ BASE_LIDAR
    assert buf.lookup("map", "lidar_link", 2 * S).almost_equal(expected, atol=1e-12)
    p = np.array([1.0, 2.0, 3.0])
    assert np.allclose(buf.lookup("map", "lidar_link", 2 * S).apply(p), MAP_ODOM[2 * S].apply(ODOM_BASE[2 * S].apply(BASE_LIDAR.apply(p))))


def test_exact_stamp_returns_stored_sample(buf):
    assert buf.lookup("odom", "base_link", 2 * S) == ODOM_BASE[2 * S]


def test_reverse_lookup_is_inverse(buf):
    forward = buf.lookup("map", "lidar_link", 1 * S)
    backward = buf.lookup("lidar_link", "map", 1 * S)
    assert backward.almost_equal(forward.inverse(), atol=1e-12)
    assert (forward @ backward).almost_equal(RigidTransform.identity(), atol=1e-12)
    # A descendant looked up from its ancestor takes the inverse-only path.
    assert buf.lookup("base_link", "map", 1 * S).almost_equal((MAP_ODOM[1 * S] @ ODOM_BASE[1 * S]).inverse(), atol=1e-12)


def test_lookup_between_siblings(buf):
    camera_from_lidar = buf.lookup("camera_link", "lidar_link", 1 * S)
    assert camera_from_lidar.almost_equal(BASE_CAMERA.inverse() @ BASE_LIDAR, atol=1e-12)
    # Only static edges lie between the siblings, so any time (even far outside the odom data) works.
    assert buf.lookup("camera_link", "lidar_link", 500 * S).almost_equal(camera_from_lidar, atol=0)
    # Cousins across a dynamic edge go through the common ancestor.
    odom_from_lidar = buf.lookup("odom", "lidar_link", 1 * S)
    assert odom_from_lidar.almost_equal(ODOM_BASE[1 * S] @ BASE_LIDAR, atol=1e-12)


def test_same_frame_is_identity(buf):
    assert buf.lookup("base_link", "base_link", 123) == RigidTransform.identity()
    with pytest.raises(UnknownFrameError):
        buf.lookup("nowhere", "nowhere")


def test_interpolation_at_midpoint(buf):
    mid = buf.lookup("map", "odom", 1_500_000_000)
    assert np.allclose(mid.translation, [1.0, 0.0, 0.0])
    assert math.isclose(mid.yaw, 0.2, abs_tol=1e-12)
    quarter = buf.lookup("odom", "base_link", 1_250_000_000)
    assert np.allclose(quarter.translation, [1.5, 0.5, 0.0])
    assert math.isclose(quarter.yaw, 0.0, abs_tol=1e-12)
    # Each edge is interpolated on its own, then composed.
    chain = buf.lookup("map", "base_link", 1_500_000_000)
    assert chain.almost_equal(mid @ buf.lookup("odom", "base_link", 1_500_000_000), atol=1e-12)


def test_latest_common_time_is_min_of_newest_stamps(buf):
    buf.set_transform("map", "odom", 5 * S, RigidTransform.from_xyz_yaw(9.0, 0.0, 0.0, 0.0))
    buf.set_transform("odom", "base_link", 3 * S, ODOM_BASE[2 * S])
    assert buf.latest_common_time("map", "lidar_link") == 3 * S
    assert buf.latest_common_time("map", "odom") == 5 * S
    assert buf.latest_common_time("lidar_link", "camera_link") == 0  # static only
    latest = buf.lookup("map", "base_link")  # time 0 = latest common = 3 s, map->odom interpolated
    assert np.allclose(latest.translation, buf.lookup("map", "base_link", 3 * S).translation)
    assert math.isclose(buf.lookup("map", "odom", 3 * S).translation[0], 2.0 + 7.0 / 3.0)
    assert buf.can_transform("map", "lidar_link")
    assert not buf.can_transform("map", "lidar_link", 4 * S)


def test_extrapolation_into_future_names_edge_and_range(buf):
    with pytest.raises(ExtrapolationError) as info:
        buf.lookup("map", "lidar_link", 2_500_000_000)
    msg = str(info.value)
    assert "future" in msg
    assert "2.500" in msg
    assert "[1.000, 2.000]" in msg
    assert "'map' -> 'odom'" in msg or "'odom' -> 'base_link'" in msg


def test_extrapolation_into_past_names_edge_and_range():
    b = TransformBuffer()
    for sec in (1, 2, 3):
        b.set_transform("map", "odom", sec * S, RigidTransform.identity())
    for sec in (2, 3):
        b.set_transform("odom", "base_link", sec * S, RigidTransform.identity())
    assert b.can_transform("map", "odom", 1_500_000_000)
    with pytest.raises(ExtrapolationError, match="past") as info:
        b.lookup("map", "base_link", 1_500_000_000)
    msg = str(info.value)
    assert "1.500" in msg and "0.500 s before" in msg
    assert "'odom' -> 'base_link'" in msg and "[2.000, 3.000]" in msg
    assert isinstance(info.value, TransformError) and isinstance(info.value, LookupError)


def test_single_sample_edge_answers_only_its_stamp():
    b = TransformBuffer()
    b.set_transform("a", "b", 7 * S, RigidTransform.from_pose2d(1, 2, 3))
    assert b.lookup("a", "b").almost_equal(RigidTransform.from_pose2d(1, 2, 3))
    assert b.lookup("a", "b", 7 * S).almost_equal(RigidTransform.from_pose2d(1, 2, 3))
    with pytest.raises(ExtrapolationError, match=r"\[7.000, 7.000\]"):
        b.lookup("a", "b", 7 * S + 1)


def test_unknown_frame_lists_known_frames(buf):
    with pytest.raises(UnknownFrameError) as info:
        buf.lookup("map", "base_lnk")
    msg = str(info.value)
    assert "'base_lnk'" in msg
    assert "base_link, camera_link, lidar_link, map, odom" in msg
    assert "did you mean 'base_link'" in msg
    with pytest.raises(UnknownFrameError, match="no transforms"):
        TransformBuffer().lookup("map", "odom")


def test_disconnected_trees_raise_connectivity_error(buf):
    buf.set_transform("world", "other_robot", 1 * S, RigidTransform.identity())
    with pytest.raises(ConnectivityError) as info:
        buf.lookup("other_robot", "lidar_link")
    msg = str(info.value)
    assert "'world'" in msg and "'map'" in msg
    assert not buf.can_transform("other_robot", "lidar_link")


def test_invalid_edges_are_rejected(buf):
    with pytest.raises(TransformError, match="cycle"):
        buf.set_transform("lidar_link", "map", 1 * S, RigidTransform.identity())
    with pytest.raises(TransformError, match="cycle"):
        buf.set_transform("base_link", "odom", 1 * S, RigidTransform.identity())
    with pytest.raises(TransformError, match="itself"):
        buf.set_transform("map", "map", 1 * S, RigidTransform.identity())
    with pytest.raises(TransformError, match="empty"):
        buf.set_transform("", "x", 1 * S, RigidTransform.identity())
    with pytest.raises(TransformError, match="empty"):
        buf.set_transform("map", "", 1 * S, RigidTransform.identity())
    with pytest.raises(TypeError, match="nanoseconds"):
        buf.set_transform("map", "x", 1.5, RigidTransform.identity())
    with pytest.raises(TypeError, match="RigidTransform"):
        buf.set_transform("map", "x", 1, np.eye(4))
    # Rejected edges leave the tree untouched.
    assert buf.parent_of("map") is None and buf.parent_of("odom") == "map"
    assert buf.frames() == ["base_link", "camera_link", "lidar_link", "map", "odom"]


def test_reparenting_replaces_edge(buf):
    buf.set_transform("map", "base_link", 5 * S, RigidTransform.from_pose2d(4, 4, 0))
    assert buf.parent_of("base_link") == "map"
    assert buf.time_range("base_link") == (5 * S, 5 * S)
    # odom lost its only child and stays known as a leaf of map.
    assert buf.lookup("map", "lidar_link", 5 * S).almost_equal(RigidTransform.from_pose2d(4, 4, 0) @ BASE_LIDAR)
    assert "odom" in buf.frames()


def test_pruning_keeps_only_cache_time():
    b = TransformBuffer(cache_time_s=1.0)
    for i in range(31):  # 0.0 .. 3.0 s at 10 Hz
        b.set_transform("odom", "base_link", i * 100_000_000, RigidTransform.from_pose2d(i, 0, 0))
    assert b.time_range("base_link") == (2 * S, 3 * S)
    assert b.tree()["base_link"]["count"] == 11
    with pytest.raises(ExtrapolationError, match="past"):
        b.lookup("odom", "base_link", 1_900_000_000)
    # An old sample arriving late is pruned straight away.
    b.set_transform("odom", "base_link", 1 * S, RigidTransform.identity())
    assert b.time_range("base_link") == (2 * S, 3 * S)


def test_out_of_order_insertion_and_same_stamp_replaces():
    b = TransformBuffer()
    for sec in (3, 1, 2):
        b.set_transform("odom", "base_link", sec * S, RigidTransform.from_pose2d(sec, 0, 0))
    assert b.time_range("base_link") == (1 * S, 3 * S)
    assert math.isclose(b.lookup("odom", "base_link", 1_500_000_000).translation[0], 1.5)
    assert math.isclose(b.lookup("odom", "base_link", 2_500_000_000).translation[0], 2.5)
    b.set_transform("odom", "base_link", 2 * S, RigidTransform.from_pose2d(20, 0, 0))
    assert b.tree()["base_link"]["count"] == 3
    assert b.lookup("odom", "base_link", 2 * S).translation[0] == 20.0


def test_static_edges_answer_at_any_time_and_latest_wins():
    b = TransformBuffer()
    b.set_transform("base_link", "lidar", 5 * S, RigidTransform.from_pose2d(1, 0, 0), static=True)
    for t in (0, 1, 5 * S, 10**18):
        assert b.lookup("base_link", "lidar", t).translation[0] == 1.0
    b.set_transform("base_link", "lidar", 1 * S, RigidTransform.from_pose2d(2, 0, 0), static=True)
    assert b.lookup("base_link", "lidar", 7).translation[0] == 2.0
    assert b.time_range("lidar") is None
    assert b.tree()["lidar"] == {"parent": "base_link", "static": True, "oldest_ns": None, "newest_ns": None, "count": 1}


def test_introspection(buf):
    assert buf.frames() == ["base_link", "camera_link", "lidar_link", "map", "odom"]
    assert buf.parent_of("map") is None
    assert buf.parent_of("lidar_link") == "base_link"
    assert buf.time_range("odom") == (1 * S, 2 * S)
    assert buf.time_range("map") is None
    with pytest.raises(UnknownFrameError):
        buf.parent_of("nope")
    assert buf.samples("base_link") == sorted(ODOM_BASE.items())
    assert buf.samples("lidar_link") == [(0, BASE_LIDAR)]
    assert buf.samples("map") == []
    tree = buf.tree()
    assert set(tree) == {"odom", "base_link", "lidar_link", "camera_link"}
    assert tree["odom"] == {"parent": "map", "static": False, "oldest_ns": 1 * S, "newest_ns": 2 * S, "count": 2}


def test_format_tree(buf):
    buf.set_transform("world", "other_robot", 1 * S, RigidTransform.identity())
    text = buf.format_tree()
    assert text.splitlines() == [
        "map",
        "└── odom  (dynamic, 2 samples, 1.00 s buffered)",
        "    └── base_link  (dynamic, 2 samples, 1.00 s buffered)",
        "        ├── camera_link  (static)",
        "        └── lidar_link  (static)",
        "world",
        "└── other_robot  (dynamic, 1 sample, 0.00 s buffered)",
    ]
    assert TransformBuffer().format_tree() == "(no transforms)"


def test_bad_constructor_and_time_arguments(buf):
    with pytest.raises(ValueError):
        TransformBuffer(cache_time_s=0)
    with pytest.raises(ValueError):
        buf.lookup("map", "odom", -1)
    with pytest.raises(TypeError):
        buf.lookup("map", "odom", 1.5)


def test_lookup_is_fast_enough(buf):
    # Generous bound (the target is well under 100 µs) so that a loaded CI machine doesn't flake,
    # while a path search or history scan gone quadratic still fails.
    for i in range(3, 1000):
        buf.set_transform("odom", "base_link", i * 1_000_000 + 2 * S, ODOM_BASE[2 * S])
        buf.set_transform("map", "odom", i * 1_000_000 + 2 * S, MAP_ODOM[2 * S])
    n = 2000
    start = time.perf_counter()
    for i in range(n):
        buf.lookup("map", "lidar_link", 2 * S + 500_000 + i * 100_000)
    assert (time.perf_counter() - start) / n < 1e-3


def test_concurrent_writer_and_reader():
    b = TransformBuffer(cache_time_s=0.5)
    b.set_transform("base_link", "lidar", 0, BASE_LIDAR, static=True)
    b.set_transform("map", "odom", 1, RigidTransform.identity())
    b.set_transform("odom", "base_link", 1, RigidTransform.identity())
    errors: list[BaseException] = []
    done = threading.Event()
    lookups = 0

    def writer():
        try:
            for i in range(2, 5000):
                b.set_transform("map", "odom", i * 1_000_000, RigidTransform.from_pose2d(i * 1e-3, 0, 0))
                b.set_transform("odom", "base_link", i * 1_000_000, RigidTransform.from_pose2d(0, i * 1e-3, i * 1e-4))
        except BaseException as e:  # noqa: BLE001 - reported by the main thread
            errors.append(e)
        finally:
            done.set()

    def reader():
        nonlocal lookups
        try:
            while not done.is_set():
                tf = b.lookup("lidar", "map")
                assert np.all(np.isfinite(tf.translation))
                b.can_transform("map", "lidar", 3_000_000)
                b.format_tree()
                lookups += 1
        except BaseException as e:  # noqa: BLE001
            errors.append(e)

    threads = [threading.Thread(target=writer), threading.Thread(target=reader)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert not errors, errors
    assert lookups > 0
    assert b.time_range("odom")[1] == 4999 * 1_000_000
