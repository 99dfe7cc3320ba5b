"""Rigid transforms of 3-D space and unit quaternions in ROS order ``[x, y, z, w]``.

Naming follows the package convention: ``T_a_b`` maps a point given in frame ``b`` into frame
``a`` (``X_a = R_a_b @ X_b + t_a_b``), so ``T_a_b @ T_b_c == T_a_c`` and ``T_a_b`` is also the
pose of frame ``b`` in frame ``a``.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    q = np.asarray(quat_xyzw, dtype=np.float64).reshape(4)
    norm = np.linalg.norm(q)
    if not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f'not a rotation quaternion: {q.tolist()}')
    x, y, z, w = q / norm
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
    m = np.asarray(R, dtype=np.float64).reshape(3, 3)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    candidates = (trace, m[0, 0], m[1, 1], m[2, 2])
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    quat = np.array(q)
    quat /= np.linalg.norm(quat)
    return -quat if quat[3] < 0 else quat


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
        t_vec = np.asarray(t, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(t_vec)):
            raise ValueError('translation has non-finite entries')
        return cls(nearest_rotation(R), t_vec.copy())

    @classmethod
    def from_pose(cls, position: ArrayLike, quat_xyzw: ArrayLike) -> RigidTransform:
        """Make the transform of a pose: ``position`` (shape (3,)), ``quat_xyzw`` (shape (4,))."""
        return cls.from_rotation_translation(quat_xyzw_to_matrix(quat_xyzw), position)

    @classmethod
    def from_measured_pose(cls, position: ArrayLike, quat_xyzw: ArrayLike) -> RigidTransform:
        """Make the transform of a pose a sensor or a message gave, refusing broken ones.

        Unlike `from_pose` (for hand-written files, where any non-zero scale of a quaternion is
        accepted), the quaternion must be of unit length within
        `MEASURED_QUATERNION_TOLERANCE`: this is the one check every reader of mocap and pose
        messages applies before using a sample.

        Raises
        ------
        ValueError
            Saying what is wrong: a non-finite number, or a quaternion not of unit length.

        """
        values = np.concatenate([np.asarray(position, np.float64).reshape(3),
                                 np.asarray(quat_xyzw, np.float64).reshape(4)])
        if not np.all(np.isfinite(values)):
            raise ValueError(f'pose has non-finite values: {values.tolist()}')
        quat = values[3:]
        scale = float(np.abs(quat).max())  # scaled first, so a 1e-300 does not square to 0
        norm = scale * float(np.linalg.norm(quat / scale)) if scale > 0 else 0.0
        if abs(norm - 1.0) > MEASURED_QUATERNION_TOLERANCE:
            raise ValueError(f'quaternion [x, y, z, w] = {quat.tolist()} has norm {norm:.3g}, '
                             'not 1')
        return cls.from_pose(values[:3], values[3:])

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
