"""Rigid-body math: unit quaternions and 3-D rigid transforms.

Quaternions are ``numpy`` arrays in ``(x, y, z, w)`` order, as in ROS messages, and
multiplication is the Hamilton product, so ``quat_multiply(a, b)`` rotates by ``b`` first and
then by ``a`` (like ``R_a @ R_b``). Euler angles follow REP-103: roll about X, pitch about Y,
yaw about Z, composed as ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

:class:`RigidTransform` is an immutable rotation + translation; ``A @ B`` applies ``B`` first.
A transform named ``T_parent_child`` maps points expressed in ``child`` into ``parent``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

_IDENTITY_QUAT = (0.0, 0.0, 0.0, 1.0)

# Below this angle between two quaternions slerp's sin(theta) denominator loses precision, and
# normalized lerp is already exact to ~theta**3, far below float64 resolution.
_SLERP_MIN_ANGLE = 1e-6

# Tolerance when checking that a user-supplied matrix is a rotation; loose enough for matrices
# that went through float32 or a few compositions.
_ROTATION_ATOL = 1e-5


# --- validation -------------------------------------------------------------------------------

def _vector(value: Any, size: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _points(value: Any, name: str = "points") -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) and (arr.ndim != 2 or arr.shape[1] != 3):
        raise ValueError(f"{name} must have shape (3,) or (N, 3), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite")
    return arr


def _scalar(value: Any, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    return x


def _matrix(value: Any, size: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (size, size):
        raise ValueError(f"{name} must have shape ({size}, {size}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite")
    return arr


# --- unchecked kernels (inputs already validated, quaternions already unit) --------------------

def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a.tolist()
    bx, by, bz, bw = b.tolist()
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def _qconj(q: np.ndarray) -> np.ndarray:
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def _qmatrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q.tolist()
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _qrotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    # Row vectors times R^T handles (3,) and (N, 3) alike and vectorizes well for large N.
    return v @ _qmatrix(q).T


def _qnormalize(q: np.ndarray) -> np.ndarray:
    n = math.sqrt(float(q @ q))
    if n < 1e-12:
        raise ValueError(f"quaternion has (near) zero norm and no direction: {q.tolist()}")
    return q / n


def _qslerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    # q and -q are the same rotation; flip one so we travel the short way round.
    if float(q0 @ q1) < 0.0:
        q1 = -q1
    # 2*atan2(|a-b|, |a+b|) is the angle between unit vectors, accurate even when tiny (acos of
    # the dot product is not).
    theta = 2.0 * math.atan2(float(np.linalg.norm(q1 - q0)), float(np.linalg.norm(q1 + q0)))
    if theta < _SLERP_MIN_ANGLE:
        return _qnormalize(q0 + t * (q1 - q0))
    s = math.sin(theta)
    return _qnormalize((math.sin((1.0 - t) * theta) / s) * q0 + (math.sin(t * theta) / s) * q1)


def _yaw(q: np.ndarray) -> float:
    x, y, z, w = q.tolist()
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


# --- public quaternion functions ---------------------------------------------------------------

def quat_normalize(q: Any) -> np.ndarray:
    """``q`` scaled to unit length. Raises ValueError for a zero or non-finite quaternion."""
    return _qnormalize(_vector(q, 4, "quaternion"))


def quat_multiply(a: Any, b: Any) -> np.ndarray:
    """Hamilton product ``a ⊗ b``: the rotation ``b`` followed by ``a`` (``R_a @ R_b``)."""
    return _qmul(_vector(a, 4, "quaternion a"), _vector(b, 4, "quaternion b"))


def quat_conjugate(q: Any) -> np.ndarray:
    """``(-x, -y, -z, w)``; for a unit quaternion this is the inverse rotation."""
    return _qconj(_vector(q, 4, "quaternion"))


def quat_rotate(q: Any, v: Any) -> np.ndarray:
    """Rotate vector(s) ``v`` of shape (3,) or (N, 3) by ``q`` (normalized first)."""
    return _qrotate(quat_normalize(q), _points(v, "v"))


def quat_slerp(q0: Any, q1: Any, t: float) -> np.ndarray:
    """Spherical linear interpolation along the shorter arc; ``t=0`` gives ``q0``, ``t=1`` gives
    ``q1`` or ``-q1`` (the same rotation). Nearly equal inputs fall back to normalized lerp."""
    return _qslerp(quat_normalize(q0), quat_normalize(q1), _scalar(t, "t"))


def quat_from_yaw(yaw: float) -> np.ndarray:
    """Rotation by ``yaw`` radians about +Z."""
    half = 0.5 * _scalar(yaw, "yaw")
    return np.array([0.0, 0.0, math.sin(half), math.cos(half)])


def yaw_from_quat(q: Any) -> float:
    """Heading about +Z in (-pi, pi]; the yaw of the ZYX decomposition."""
    return _yaw(quat_normalize(q))


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion for ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (REP-103 fixed-axis roll, pitch, yaw)."""
    hr, hp, hy = (0.5 * _scalar(a, n) for a, n in ((roll, "roll"), (pitch, "pitch"), (yaw, "yaw")))
    cr, sr = math.cos(hr), math.sin(hr)
    cp, sp = math.cos(hp), math.sin(hp)
    cy, sy = math.cos(hy), math.sin(hy)
    return np.array([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])


def rpy_from_quat(q: Any) -> tuple[float, float, float]:
    """``(roll, pitch, yaw)`` with pitch in [-pi/2, pi/2]; inverse of :func:`quat_from_rpy`.
    At pitch = ±pi/2 (gimbal lock) only roll ∓ yaw is defined; yaw is then reported as 0."""
    x, y, z, w = quat_normalize(q).tolist()
    # Entries of the rotation matrix: R21 = cos(p) sin(r), R22 = cos(p) cos(r), R20 = -sin(p).
    r21, r22 = 2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)
    sin_p = 2.0 * (w * y - z * x)
    cos_p = math.hypot(r21, r22)
    # atan2 rather than asin: accurate near ±pi/2 and immune to |sin_p| rounding past 1.
    pitch = math.atan2(sin_p, cos_p)
    if cos_p < 1e-8:
        # Both remaining atan2 pairs are ~0/0 here. The matrix depends only on roll - yaw
        # (pitch > 0) or roll + yaw (pitch < 0), readable from R01 and R11.
        r01, r11 = 2.0 * (x * y - z * w), 1.0 - 2.0 * (x * x + z * z)
        return math.atan2(r01 if sin_p > 0 else -r01, r11), pitch, 0.0
    return math.atan2(r21, r22), pitch, math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def matrix_from_quat(q: Any) -> np.ndarray:
    """3×3 rotation matrix of ``q`` (normalized first)."""
    return _qmatrix(quat_normalize(q))


def quat_from_matrix(R: Any) -> np.ndarray:
    """Unit quaternion (with ``w >= 0``) of a 3×3 rotation matrix. Raises ValueError if ``R`` is
    not orthonormal with determinant +1 (within 1e-5)."""
    R = _matrix(R, 3, "rotation matrix")
    if not np.allclose(R @ R.T, np.eye(3), atol=_ROTATION_ATOL) or np.linalg.det(R) < 0:
        raise ValueError(f"not a rotation matrix (must be orthonormal with det +1): {R.tolist()}")
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R.tolist()
    # Shepperd's method: divide by the largest of the four candidate terms, so the square root
    # is never taken of a number near zero.
    trace = m00 + m11 + m22
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = 0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = (m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = (m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s
    out = _qnormalize(np.array(q))
    return -out if out[3] < 0 else out


# --- rigid transforms --------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class RigidTransform:
    """An immutable rigid transform ``p' = R(rotation) p + translation``.

    ``rotation`` is normalized on construction and both arrays are read-only copies, so a
    transform can be shared between threads and cached safely. ``==`` is exact; use
    :meth:`almost_equal` for tolerance and to treat ``q`` and ``-q`` as the same rotation.
    """

    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.array(_IDENTITY_QUAT))

    def __post_init__(self) -> None:
        t = np.array(_vector(self.translation, 3, "translation"))
        q = _qnormalize(_vector(self.rotation, 4, "rotation"))
        t.setflags(write=False)
        q.setflags(write=False)
        object.__setattr__(self, "translation", t)
        object.__setattr__(self, "rotation", q)

    @classmethod
    def _trusted(cls, translation: np.ndarray, rotation: np.ndarray) -> RigidTransform:
        # Internal fast path for results of our own math, whose inputs were validated already;
        # skipping __post_init__ keeps buffer lookups cheap.
        obj = object.__new__(cls)
        translation.setflags(write=False)
        rotation.setflags(write=False)
        object.__setattr__(obj, "translation", translation)
        object.__setattr__(obj, "rotation", rotation)
        return obj

    @classmethod
    def identity(cls) -> RigidTransform:
        return cls._trusted(np.zeros(3), np.array(_IDENTITY_QUAT))

    @classmethod
    def from_matrix(cls, M: Any) -> RigidTransform:
        """From a 4×4 homogeneous matrix whose last row is ``[0, 0, 0, 1]``."""
        M = _matrix(M, 4, "homogeneous matrix")
        if not np.allclose(M[3], (0.0, 0.0, 0.0, 1.0), atol=_ROTATION_ATOL):
            raise ValueError(f"last row of a homogeneous transform must be [0, 0, 0, 1], got {M[3].tolist()}")
        return cls._trusted(M[:3, 3].copy(), quat_from_matrix(M[:3, :3]))

    @classmethod
    def from_xyz_yaw(cls, x: float, y: float, z: float, yaw: float) -> RigidTransform:
        """Translation ``(x, y, z)`` and a rotation of ``yaw`` radians about +Z."""
        t = np.array([_scalar(x, "x"), _scalar(y, "y"), _scalar(z, "z")])
        return cls._trusted(t, quat_from_yaw(yaw))

    @classmethod
    def from_pose2d(cls, x: float, y: float, theta: float) -> RigidTransform:
        """A planar pose (``z = 0``), as used by odometry and 2-D navigation."""
        return cls.from_xyz_yaw(x, y, 0.0, theta)

    def __matmul__(self, other: RigidTransform) -> RigidTransform:
        """Composition: ``(A @ B).apply(p) == A.apply(B.apply(p))``, so
        ``T_a_b @ T_b_c == T_a_c``."""
        if not isinstance(other, RigidTransform):
            return NotImplemented
        t = self.translation + _qrotate(self.rotation, other.translation)
        return RigidTransform._trusted(t, _qmul(self.rotation, other.rotation))

    def inverse(self) -> RigidTransform:
        """The transform undoing this one: ``T_a_b.inverse() == T_b_a``."""
        q = _qconj(self.rotation)
        return RigidTransform._trusted(-_qrotate(q, self.translation), q)

    def apply(self, points: Any) -> np.ndarray:
        """Transform point(s) of shape (3,) or (N, 3)."""
        return _qrotate(self.rotation, _points(points)) + self.translation

    def interpolate(self, other: RigidTransform, t: float) -> RigidTransform:
        """Blend towards ``other``: translation linearly, rotation by slerp. ``t=0`` returns
        ``self``, ``t=1`` returns ``other`` (values outside [0, 1] extrapolate)."""
        if not isinstance(other, RigidTransform):
            raise TypeError(f"can only interpolate with a RigidTransform, got {type(other).__name__}")
        t = _scalar(t, "t")
        return RigidTransform._trusted(
            self.translation + t * (other.translation - self.translation),
            _qslerp(self.rotation, other.rotation, t),
        )

    def as_matrix(self) -> np.ndarray:
        """4×4 homogeneous matrix."""
        M = np.eye(4)
        M[:3, :3] = _qmatrix(self.rotation)
        M[:3, 3] = self.translation
        return M

    @property
    def yaw(self) -> float:
        """Heading about +Z in (-pi, pi]."""
        return _yaw(self.rotation)

    def almost_equal(self, other: RigidTransform, atol: float = 1e-9) -> bool:
        """Element-wise closeness within ``atol``, counting ``q`` and ``-q`` as equal."""
        if not np.allclose(self.translation, other.translation, rtol=0.0, atol=atol):
            return False
        q, r = self.rotation, other.rotation
        return bool(np.allclose(q, r, rtol=0.0, atol=atol) or np.allclose(q, -r, rtol=0.0, atol=atol))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RigidTransform):
            return NotImplemented
        return bool(np.array_equal(self.translation, other.translation) and np.array_equal(self.rotation, other.rotation))

    def __hash__(self) -> int:
        # Hash floats, not bytes, so 0.0 and -0.0 (which compare equal) hash alike.
        return hash((tuple(self.translation.tolist()), tuple(self.rotation.tolist())))

    def __repr__(self) -> str:
        return f"RigidTransform(translation={self.translation.tolist()}, rotation={self.rotation.tolist()})"
