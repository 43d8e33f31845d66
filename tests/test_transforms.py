import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sojourn.core.transforms import (
    RigidTransform,
    matrix_from_quat,
    quat_conjugate,
    quat_from_matrix,
    quat_from_rpy,
    quat_from_yaw,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_slerp,
    rpy_from_quat,
    yaw_from_quat,
)

DETERMINISTIC = settings(derandomize=True, database=None, deadline=None, max_examples=150)

IDENTITY_Q = np.array([0.0, 0.0, 0.0, 1.0])

finite = st.floats(-100.0, 100.0, allow_nan=False)
quaternions = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1
).map(quat_normalize)
vectors = st.lists(finite, min_size=3, max_size=3).map(np.array)
transforms = st.builds(RigidTransform, translation=vectors, rotation=quaternions)


def same_rotation(q, r, atol=1e-9):
    return np.allclose(q, r, atol=atol) or np.allclose(q, -np.asarray(r), atol=atol)


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# --- quaternions -------------------------------------------------------------------------------

@DETERMINISTIC
@given(quaternions)
def test_quaternion_times_conjugate_is_identity(q):
    assert np.allclose(quat_multiply(q, quat_conjugate(q)), IDENTITY_Q, atol=1e-12)
    assert np.allclose(quat_multiply(IDENTITY_Q, q), q)
    assert np.allclose(quat_multiply(q, IDENTITY_Q), q)


@DETERMINISTIC
@given(quaternions, quaternions)
def test_multiply_matches_matrix_product_order(a, b):
    # a ⊗ b must mean "b first, then a", exactly like R_a @ R_b.
    assert np.allclose(matrix_from_quat(quat_multiply(a, b)), matrix_from_quat(a) @ matrix_from_quat(b), atol=1e-12)


@DETERMINISTIC
@given(quaternions, quaternions, quaternions)
def test_multiply_is_associative_and_keeps_unit_norm(a, b, c):
    left = quat_multiply(quat_multiply(a, b), c)
    assert np.allclose(left, quat_multiply(a, quat_multiply(b, c)), atol=1e-12)
    assert math.isclose(np.linalg.norm(left), 1.0, abs_tol=1e-12)


def test_quat_normalize():
    assert np.allclose(quat_normalize([0, 0, 0, 2]), IDENTITY_Q)
    assert np.allclose(quat_normalize([1, 1, 1, 1]), [0.5] * 4)
    with pytest.raises(ValueError, match="zero norm"):
        quat_normalize([0, 0, 0, 0])


@DETERMINISTIC
@given(quaternions, vectors)
def test_rotate_matches_matrix(q, v):
    assert np.allclose(quat_rotate(q, v), matrix_from_quat(q) @ v, atol=1e-9)


def test_rotate_batch_and_known_rotation():
    q = quat_from_yaw(math.pi / 2)
    assert np.allclose(quat_rotate(q, [1, 0, 0]), [0, 1, 0])
    pts = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1]])
    out = quat_rotate(q, pts)
    assert out.shape == (3, 3)
    assert np.allclose(out, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    # An unnormalized quaternion still rotates without scaling.
    assert np.allclose(quat_rotate(3 * q, [1, 0, 0]), [0, 1, 0])


def test_slerp_endpoints_and_midpoint():
    q0, q1 = quat_from_yaw(0.2), quat_from_yaw(1.4)
    assert np.allclose(quat_slerp(q0, q1, 0.0), q0)
    assert np.allclose(quat_slerp(q0, q1, 1.0), q1)
    assert math.isclose(yaw_from_quat(quat_slerp(q0, q1, 0.5)), 0.8, abs_tol=1e-12)
    assert math.isclose(yaw_from_quat(quat_slerp(q0, q1, 0.25)), 0.5, abs_tol=1e-12)


def test_slerp_takes_shortest_path():
    # -q1 is the same rotation; slerp must not swing the long way round.
    q0, q1 = quat_from_yaw(0.0), quat_from_yaw(1.0)
    assert same_rotation(quat_slerp(q0, -q1, 0.5), quat_from_yaw(0.5))
    # 170° to -170° is a 20° step through 180°, not 340° through 0°.
    mid = quat_slerp(quat_from_yaw(math.radians(170)), quat_from_yaw(math.radians(-170)), 0.5)
    assert math.isclose(abs(yaw_from_quat(mid)), math.pi, abs_tol=1e-9)


def test_slerp_nearly_equal_quaternions_is_stable():
    q0 = quat_from_yaw(0.3)
    q1 = quat_from_yaw(0.3 + 1e-9)
    for t in (0.0, 0.3, 1.0):
        q = quat_slerp(q0, q1, t)
        assert np.all(np.isfinite(q))
        assert math.isclose(np.linalg.norm(q), 1.0, abs_tol=1e-15)
        assert math.isclose(yaw_from_quat(q), 0.3 + t * 1e-9, abs_tol=1e-15)
    assert np.allclose(quat_slerp(q0, q0, 0.7), q0)


@DETERMINISTIC
@given(quaternions, quaternions, st.floats(0.0, 1.0))
def test_slerp_stays_on_the_arc(q0, q1, t):
    q = quat_slerp(q0, q1, t)
    assert math.isclose(np.linalg.norm(q), 1.0, abs_tol=1e-12)
    # The angle from q0 is t times the total (shortest) angle.
    angle = lambda a, b: 2 * math.acos(min(1.0, abs(float(np.dot(a, b)))))
    assert math.isclose(angle(q0, q), t * angle(q0, q1), abs_tol=1e-6)


def test_yaw_round_trip_and_wrap():
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.0):
        assert math.isclose(yaw_from_quat(quat_from_yaw(yaw)), yaw, abs_tol=1e-12)
    assert math.isclose(yaw_from_quat(quat_from_yaw(2 * math.pi + 0.25)), 0.25, abs_tol=1e-12)


@DETERMINISTIC
@given(st.floats(-3.1, 3.1), st.floats(-1.55, 1.55), st.floats(-3.1, 3.1))
def test_rpy_round_trip_and_rep103_convention(roll, pitch, yaw):
    q = quat_from_rpy(roll, pitch, yaw)
    assert np.allclose(rpy_from_quat(q), (roll, pitch, yaw), atol=1e-9)
    assert np.allclose(matrix_from_quat(q), rz(yaw) @ ry(pitch) @ rx(roll), atol=1e-12)


def test_rpy_pure_axes():
    assert np.allclose(quat_from_rpy(0, 0, 0.7), quat_from_yaw(0.7))
    assert np.allclose(rpy_from_quat(quat_from_rpy(0.4, 0, 0)), (0.4, 0, 0))


@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-7, math.pi / 2 - 1e-9, -math.pi / 2 + 1e-10])
def test_rpy_at_gimbal_lock_reproduces_the_rotation(pitch):
    # Roll and yaw are not unique here, but the angles returned must give back the same rotation.
    q = quat_from_rpy(0.3, pitch, 0.1)
    r, p, y = rpy_from_quat(q)
    assert math.isclose(p, pitch, abs_tol=1e-8)
    assert np.allclose(matrix_from_quat(quat_from_rpy(r, p, y)), matrix_from_quat(q), atol=1e-8)


@DETERMINISTIC
@given(quaternions)
def test_matrix_quat_round_trip(q):
    R = matrix_from_quat(q)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert math.isclose(np.linalg.det(R), 1.0, abs_tol=1e-12)
    back = quat_from_matrix(R)
    assert back[3] >= 0
    assert same_rotation(back, q, atol=1e-9)


@pytest.mark.parametrize("R", [rx(math.pi), ry(math.pi), rz(math.pi), rx(3.0) @ ry(0.1), np.eye(3)])
def test_quat_from_matrix_every_branch(R):
    # Rotations by ~180° have trace <= 0 and exercise the non-trace branches of Shepperd's method.
    assert np.allclose(matrix_from_quat(quat_from_matrix(R)), R, atol=1e-12)


def test_quat_from_matrix_rejects_non_rotations():
    with pytest.raises(ValueError, match="not a rotation"):
        quat_from_matrix(2 * np.eye(3))
    with pytest.raises(ValueError, match="not a rotation"):
        quat_from_matrix(np.diag([1.0, 1.0, -1.0]))  # a reflection
    with pytest.raises(ValueError, match=r"shape \(3, 3\)"):
        quat_from_matrix(np.eye(4))


@pytest.mark.parametrize(
    "call",
    [
        lambda: quat_multiply([0, 0, 1], [0, 0, 0, 1]),
        lambda: quat_conjugate(np.zeros((2, 4))),
        lambda: quat_rotate([0, 0, 0, 1], [1, 2]),
        lambda: quat_rotate([0, 0, 0, 1], np.zeros((4, 2))),
        lambda: quat_normalize([0, 0, math.nan, 1]),
        lambda: quat_slerp([0, 0, 0, 1], [0, 0, 0, 1], math.inf),
        lambda: quat_from_yaw(math.nan),
        lambda: matrix_from_quat([1, 0, 0]),
    ],
)
def test_bad_quaternion_inputs_raise_value_error(call):
    with pytest.raises(ValueError):
        call()


# --- RigidTransform ----------------------------------------------------------------------------

def test_construction_normalizes_and_freezes():
    tf = RigidTransform([1, 2, 3], [0, 0, 0, 2])
    assert tf.translation.dtype == np.float64 and tf.rotation.dtype == np.float64
    assert np.array_equal(tf.rotation, IDENTITY_Q)
    with pytest.raises(ValueError):
        tf.translation[0] = 5.0
    with pytest.raises(AttributeError):
        tf.translation = np.zeros(3)  # type: ignore[misc]
    # The caller's array is copied, not aliased.
    src = np.array([1.0, 2.0, 3.0])
    tf = RigidTransform(src)
    src[0] = 99.0
    assert tf.translation[0] == 1.0
    assert RigidTransform() == RigidTransform.identity()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"translation": [1, 2]}, r"translation must have shape \(3,\)"),
        ({"translation": [[1, 2, 3]]}, r"translation must have shape \(3,\)"),
        ({"rotation": [0, 0, 1]}, r"rotation must have shape \(4,\)"),
        ({"translation": [0, math.inf, 0]}, "translation must be finite"),
        ({"rotation": [0, 0, 0, math.nan]}, "rotation must be finite"),
        ({"rotation": [0, 0, 0, 0]}, "zero norm"),
    ],
)
def test_bad_transform_inputs_raise_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RigidTransform(**kwargs)


def test_apply_validates_points():
    tf = RigidTransform.from_xyz_yaw(1, 0, 0, 0)
    with pytest.raises(ValueError, match=r"\(3,\) or \(N, 3\)"):
        tf.apply([1, 2])
    with pytest.raises(ValueError, match=r"\(3,\) or \(N, 3\)"):
        tf.apply(np.zeros((2, 2, 3)))
    assert tf.apply(np.zeros((0, 3))).shape == (0, 3)


def test_apply_known_pose():
    # A robot at (1, 2) facing +Y sees a point 1 m ahead at (1, 3) in the world.
    pose = RigidTransform.from_pose2d(1.0, 2.0, math.pi / 2)
    assert np.allclose(pose.apply([1.0, 0.0, 0.0]), [1.0, 3.0, 0.0])
    assert np.allclose(pose.apply([[1.0, 0, 0], [0, 1.0, 0]]), [[1.0, 3.0, 0], [0.0, 2.0, 0]])
    assert math.isclose(pose.yaw, math.pi / 2)
    assert pose.almost_equal(RigidTransform.from_xyz_yaw(1.0, 2.0, 0.0, math.pi / 2))


@DETERMINISTIC
@given(transforms, transforms, vectors)
def test_composition_applies_right_operand_first(a, b, p):
    assert np.allclose((a @ b).apply(p), a.apply(b.apply(p)), atol=1e-8)


@DETERMINISTIC
@given(transforms, transforms, transforms)
def test_composition_is_associative(a, b, c):
    assert ((a @ b) @ c).almost_equal(a @ (b @ c), atol=1e-9)


@DETERMINISTIC
@given(transforms, vectors)
def test_inverse(a, p):
    assert (a @ a.inverse()).almost_equal(RigidTransform.identity(), atol=1e-9)
    assert (a.inverse() @ a).almost_equal(RigidTransform.identity(), atol=1e-9)
    assert np.allclose(a.inverse().apply(a.apply(p)), p, atol=1e-8)


@DETERMINISTIC
@given(transforms, vectors)
def test_matrix_round_trip(a, p):
    M = a.as_matrix()
    assert np.allclose(M[3], [0, 0, 0, 1])
    assert np.allclose(M @ np.append(p, 1.0), np.append(a.apply(p), 1.0), atol=1e-8)
    assert RigidTransform.from_matrix(M).almost_equal(a, atol=1e-9)


def test_from_matrix_rejects_bad_input():
    M = np.eye(4)
    M[3, 0] = 1.0
    with pytest.raises(ValueError, match=r"last row"):
        RigidTransform.from_matrix(M)
    with pytest.raises(ValueError, match=r"shape \(4, 4\)"):
        RigidTransform.from_matrix(np.eye(3))
    M = np.eye(4)
    M[:3, :3] *= 2
    with pytest.raises(ValueError, match="not a rotation"):
        RigidTransform.from_matrix(M)


def test_interpolate():
    a = RigidTransform.from_xyz_yaw(0.0, 0.0, 0.0, 0.0)
    b = RigidTransform.from_xyz_yaw(2.0, 4.0, -2.0, 1.0)
    assert a.interpolate(b, 0.0).almost_equal(a)
    assert a.interpolate(b, 1.0).almost_equal(b)
    mid = a.interpolate(b, 0.5)
    assert np.allclose(mid.translation, [1.0, 2.0, -1.0])
    assert math.isclose(mid.yaw, 0.5, abs_tol=1e-12)
    with pytest.raises(TypeError):
        a.interpolate("b", 0.5)  # type: ignore[arg-type]


def test_almost_equal_treats_q_and_minus_q_alike():
    a = RigidTransform([1, 2, 3], quat_from_yaw(0.4))
    b = RigidTransform([1, 2, 3], -quat_from_yaw(0.4))
    assert a != b  # exact equality compares the stored numbers
    assert a.almost_equal(b)
    assert not a.almost_equal(RigidTransform([1, 2, 3 + 1e-6], quat_from_yaw(0.4)))
    assert a.almost_equal(RigidTransform([1, 2, 3 + 1e-6], quat_from_yaw(0.4)), atol=1e-5)
    assert not a.almost_equal(RigidTransform([1, 2, 3], quat_from_yaw(0.41)), atol=1e-4)


def test_equality_and_hash():
    a = RigidTransform.from_xyz_yaw(1, 2, 3, 0.5)
    b = RigidTransform.from_xyz_yaw(1, 2, 3, 0.5)
    assert a == b and hash(a) == hash(b)
    assert RigidTransform([0.0, 0, 0]) == RigidTransform([-0.0, 0, 0])
    assert hash(RigidTransform([0.0, 0, 0])) == hash(RigidTransform([-0.0, 0, 0]))
    assert len({a, b, RigidTransform.identity()}) == 2
    assert a != "a"
