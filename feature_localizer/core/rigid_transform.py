"""Rigid transforms of 3-D space and unit quaternions in ROS order ``[x, y, z, w]``.

Naming follows the package convention: ``T_a_b`` maps a point given in frame ``b`` into frame
``a`` (``X_a = R_a_b @ X_b + t_a_b``), so ``T_a_b @ T_b_c == T_a_c`` and ``T_a_b`` is also the
pose of frame ``b`` in frame ``a``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Largest deviation of ``R.T @ R`` from identity still taken as a rotation (rounded yaml
#: values); such a matrix is then projected exactly onto SO(3).
ROTATION_TOLERANCE = 1e-4

#: Largest deviation of a measured quaternion's norm from 1 still taken as a rotation. A
#: sensor or a message sends unit quaternions (up to float32 rounding); one far from unit
#: length (zero, 1e-300, garbage) is a broken sample, as tf2 also refuses such transforms.
MEASURED_QUATERNION_TOLERANCE = 0.01


def quat_xyzw_to_matrix(quat_xyzw: ArrayLike) -> FloatArray:
    """Return the rotation matrix of a quaternion.

    The matrix of a unit quaternion is orthonormal with determinant +1 up to rounding, so it
    needs no projection onto SO(3) afterwards.

    Parameters
    ----------
    quat_xyzw : array_like, shape (4,)
        Quaternion ``[x, y, z, w]``; it is normalised first, so any non-zero scale works.

    Returns
    -------
    ndarray, shape (3, 3), float64
        The rotation matrix.

    Raises
    ------
    ValueError
        If the quaternion is not finite or has zero norm.

    """
    x, y, z, w = _four_floats(quat_xyzw)
    norm = math.hypot(x, y, z, w)  # scaled inside: no 1e-300 squares to 0, no 1e300 to inf
    if not math.isfinite(norm) or norm < 1e-12:
        raise ValueError(f'not a rotation quaternion: {[x, y, z, w]}')
    return _unit_quaternion_matrix(x / norm, y / norm, z / norm, w / norm)


def _four_floats(quat_xyzw: ArrayLike) -> list[float]:
    """Return the four components as Python floats (a ValueError for another shape)."""
    values: list[float] = np.asarray(quat_xyzw, dtype=np.float64).reshape(4).tolist()
    return values


def _unit_quaternion_matrix(x: float, y: float, z: float, w: float) -> FloatArray:
    """Return the rotation matrix of the unit quaternion ``[x, y, z, w]`` (scalar arithmetic)."""
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat_xyzw(R: ArrayLike) -> FloatArray:
    """Return the unit quaternion ``[x, y, z, w]`` of a rotation matrix, with ``w >= 0``.

    Shepperd's method (Shepperd 1978, "Quaternion from rotation matrix"): the largest of the
    four squared components is taken from the diagonal, the others from off-diagonal sums, which
    keeps the result accurate for every rotation.

    Parameters
    ----------
    R : array_like, shape (3, 3)
        A rotation matrix.

    Returns
    -------
    ndarray, shape (4,), float64

    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = (
        np.asarray(R, dtype=np.float64).reshape(3, 3).tolist())  # scalar arithmetic: fast
    trace = m00 + m11 + m22
    largest = max(trace, m00, m11, m22)
    if largest == trace:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = [(m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, s / 4]
    elif largest == m00:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = [s / 4, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s]
    elif largest == m11:
        s = 2.0 * math.sqrt(1.0 - m00 + m11 - m22)
        q = [(m01 + m10) / s, s / 4, (m12 + m21) / s, (m02 - m20) / s]
    else:
        s = 2.0 * math.sqrt(1.0 - m00 - m11 + m22)
        q = [(m02 + m20) / s, (m12 + m21) / s, s / 4, (m10 - m01) / s]
    norm = math.hypot(*q)
    sign = -1.0 if q[3] < 0 else 1.0
    return np.array([sign * v / norm for v in q])


def world_rotation_vector(R_from: ArrayLike, R_to: ArrayLike) -> FloatArray:
    """Return the rotation vector (rad, world axes) turning ``R_from`` into ``R_to``.

    log(R_to · R_fromᵀ): the turn applied on the left, about the world axes.
    """
    turn = np.asarray(R_to, np.float64) @ np.asarray(R_from, np.float64).T
    rotation, _ = cv2.Rodrigues(turn)
    return np.asarray(rotation, np.float64).reshape(3)


def nearest_rotation(M: ArrayLike) -> FloatArray:
    """Return the rotation closest to ``M`` in the Frobenius norm (SVD projection onto SO(3)).

    Raises
    ------
    ValueError
        If ``M`` is not within `ROTATION_TOLERANCE` of a rotation (not orthonormal, or a
        reflection).

    """
    m = np.asarray(M, dtype=np.float64).reshape(3, 3)
    if not np.all(np.isfinite(m)):
        raise ValueError('rotation has non-finite entries')
    deviation = float(np.max(np.abs(m.T @ m - np.eye(3))))
    if deviation > ROTATION_TOLERANCE:
        raise ValueError(f'not orthonormal (max |R^T R - I| = {deviation:.3g})')
    if np.linalg.det(m) < 0:
        raise ValueError('a reflection (det < 0), not a rotation')
    u, _, vt = np.linalg.svd(m)
    rotation: FloatArray = u @ vt
    return rotation


@dataclass(frozen=True)
class RigidTransform:
    """A rotation and a translation, ``X_a = R @ X_b + t`` for a transform named ``T_a_b``.

    Attributes
    ----------
    R : ndarray, shape (3, 3), float64
        Rotation matrix.
    t : ndarray, shape (3,), float64
        Translation, in the units of the frames (metres throughout the package).

    """

    R: FloatArray
    t: FloatArray

    @classmethod
    def identity(cls) -> RigidTransform:
        """Return the transform that changes nothing."""
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_matrix(cls, T: ArrayLike) -> RigidTransform:
        """Make the transform of a homogeneous 4x4 matrix ``[[R, t], [0, 0, 0, 1]]``.

        Raises
        ------
        ValueError
            If the last row is not ``[0, 0, 0, 1]`` or the upper-left block is no rotation.

        """
        m = np.asarray(T, dtype=np.float64).reshape(4, 4)
        if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
            raise ValueError(f'last row must be [0, 0, 0, 1], got {m[3].tolist()}')
        return cls.from_rotation_translation(m[:3, :3], m[:3, 3])

    @classmethod
    def from_rotation_translation(cls, R: ArrayLike, t: ArrayLike) -> RigidTransform:
        """Make the transform of a rotation (shape (3, 3)) and a translation (shape (3,))."""
        return cls(nearest_rotation(R), _finite_translation(t))

    @classmethod
    def from_pose(cls, position: ArrayLike, quat_xyzw: ArrayLike) -> RigidTransform:
        """Make the transform of a pose: ``position`` (shape (3,)), ``quat_xyzw`` (shape (4,))."""
        return cls(quat_xyzw_to_matrix(quat_xyzw), _finite_translation(position))

    @classmethod
    def from_measured_pose(cls, position: ArrayLike, quat_xyzw: ArrayLike) -> RigidTransform:
        """Make the transform of a pose a sensor or a message gave, refusing broken ones.

        Unlike `from_pose` (for hand-written files, where any non-zero scale of a quaternion is
        accepted), the quaternion must be of unit length within
        `MEASURED_QUATERNION_TOLERANCE`: this is the one check every reader of mocap and pose
        messages applies before using a sample. Scalar arithmetic throughout: ground truth
        comes at the mocap rate, into processes whose other threads need the interpreter.

        Raises
        ------
        ValueError
            Saying what is wrong: a non-finite number, or a quaternion not of unit length.

        """
        t = np.asarray(position, dtype=np.float64).reshape(3)
        quat = _four_floats(quat_xyzw)
        values = [*t.tolist(), *quat]
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f'pose has non-finite values: {values}')
        norm = math.hypot(*quat)  # scaled inside, so a 1e-300 does not square to 0
        if abs(norm - 1.0) > MEASURED_QUATERNION_TOLERANCE:
            raise ValueError(f'quaternion [x, y, z, w] = {quat} has norm {norm:.3g}, not 1')
        x, y, z, w = (v / norm for v in quat)
        return cls(_unit_quaternion_matrix(x, y, z, w), t.copy())

    @property
    def quat_xyzw(self) -> FloatArray:
        """Rotation as a unit quaternion ``[x, y, z, w]`` with ``w >= 0``."""
        return matrix_to_quat_xyzw(self.R)

    def as_matrix(self) -> FloatArray:
        """Return the homogeneous 4x4 matrix, float64."""
        m = np.eye(4)
        m[:3, :3] = self.R
        m[:3, 3] = self.t
        return m

    def inverse(self) -> RigidTransform:
        """Return ``T_b_a`` for ``T_a_b``."""
        return RigidTransform(self.R.T, -self.R.T @ self.t)

    def __matmul__(self, other: RigidTransform) -> RigidTransform:
        """Compose: ``T_a_b @ T_b_c`` is ``T_a_c``."""
        return RigidTransform(self.R @ other.R, self.R @ other.t + self.t)

    def apply(self, points: ArrayLike) -> FloatArray:
        """Map points from frame ``b`` into frame ``a``; shape (3,) or (N, 3) in and out."""
        pts = np.asarray(points, dtype=np.float64)
        return pts @ self.R.T + self.t


def _finite_translation(t: ArrayLike) -> FloatArray:
    """Return a translation as a new float64 array, shape (3,); ValueError if not finite."""
    t_vec = np.array(t, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(t_vec)):
        raise ValueError('translation has non-finite entries')
    return t_vec
