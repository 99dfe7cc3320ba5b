"""From ROS's frame conventions to the ones a flight controller's MAVLink takes.

ROS (REP 103) uses x forward, y left, z up for bodies and a z-up world; MAVLink's local frames
are z down: ``MAV_FRAME_LOCAL_FRD`` (x forward, y right, z down, forward being the world's x
axis here, which is not north) and the body frame FRD. Both changes are the rotation S by 180°
about x, ``diag(1, -1, -1)``: a pose ``T_world_body`` becomes ``S · T_world_body · S`` (its
quaternion (w, x, y, z) becomes (w, x, −y, −z)), and a covariance of this package's layout
(position, then rotation about the world axes) becomes ``B Σ Bᵀ`` with ``B = diag(S, S)``.
Where the world frame is east-north-up (REP 105's ``map`` when aligned with geography),
``MAV_FRAME_LOCAL_NED`` takes it instead: world rotation N (x ← y, y ← x, z ← −z), body S.

MAVLink states attitude uncertainty for roll, pitch and yaw (ZYX Euler angles); a small
rotation δθ about the world axes changes the angles by ``E⁻¹ δθ`` with ``E = [Rz·Ry·x̂, Rz·ŷ,
ẑ]`` (the world-frame axes of the three rotations), so their covariance is ``E⁻¹ Σ E⁻ᵀ``.
"""

from __future__ import annotations

import math

import numpy as np

from feature_localizer.core.rigid_transform import FloatArray, RigidTransform

#: Rotation by 180° about x: FLU ↔ FRD, z-up world ↔ z-down world.
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])
#: East-north-up to north-east-down.
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: The world rotation into each MAVLink local frame this package sends in.
MAVLINK_WORLDS = {'local_frd': FLU_TO_FRD, 'local_ned': ENU_TO_NED}


def pose_to_mavlink(T_world_body: RigidTransform, world: str) -> RigidTransform:
    """Return the FRD body's pose in MAVLink local frame ``world`` from an FLU body's (ROS)."""
    W = MAVLINK_WORLDS[world]
    return RigidTransform(W @ T_world_body.R @ FLU_TO_FRD, W @ T_world_body.t)


def covariance_to_mavlink(covariance: FloatArray, world: str) -> FloatArray:
    """Return a 6×6 covariance (position, rotation about world axes) in MAVLink ``world``."""
    B = np.zeros((6, 6))
    B[:3, :3] = B[3:, 3:] = MAVLINK_WORLDS[world]
    return np.asarray(B @ covariance @ B.T, np.float64)


def euler_zyx(R: FloatArray) -> tuple[float, float, float]:
    """Return roll, pitch, yaw (radians) with ``R = Rz(yaw) · Ry(pitch) · Rx(roll)``."""
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    roll = math.atan2(float(R[2, 1]), float(R[2, 2]))
    yaw = math.atan2(float(R[1, 0]), float(R[0, 0]))
    return roll, pitch, yaw


def euler_covariance(R: FloatArray, covariance: FloatArray) -> FloatArray:
    """Return the 6×6 covariance with its rotation part as roll, pitch, yaw (see module).

    Raises
    ------
    ValueError
        At pitch ±90°, where roll and yaw are not defined apart (gimbal lock).

    """
    _, pitch, yaw = euler_zyx(R)
    if abs(math.cos(pitch)) < 1e-6:
        raise ValueError('pitch is ±90°: roll and yaw cannot be told apart')
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    E = np.array([[cy * cp, -sy, 0.0], [sy * cp, cy, 0.0], [-sp, 0.0, 1.0]])
    J = np.eye(6)
    J[3:, 3:] = np.linalg.inv(E)
    moved = J @ covariance @ J.T
    return np.asarray((moved + moved.T) / 2, np.float64)


def upper_triangle(matrix: FloatArray) -> list[float]:
    """Return the 21 entries of a 6×6 matrix's upper right triangle, row by row (MAVLink)."""
    return [float(matrix[i, j]) for i in range(6) for j in range(i, 6)]
