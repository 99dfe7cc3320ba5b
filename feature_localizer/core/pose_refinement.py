"""Refinement of the decomposed pose on the known ground plane.

The decomposition estimates the plane as well as the motion (eight degrees of freedom for six
unknowns), so its pose is noisier than it need be. The plane is known from the map camera's
pose: the map keypoints of the inlier matches are points of the ground whose world coordinates
follow exactly, and the frame camera's pose is refined by Levenberg–Marquardt on their
reprojection error in the frame (planar PnP), starting from the decomposition.

`pose_covariance` gives the refined pose's 6×6 covariance from the same problem: the Jacobian
J of the reprojection residuals at the solution, scaled by the residuals actually observed,
Σ = s² (JᵀJ)⁻¹ with s² = Σr² / (2N − 6), the Gauss–Newton approximation (Hartley & Zisserman,
*Multiple View Geometry*, 2nd ed., §5.2.3 and §A6.4). Parameters: the camera position in the
world (x, y, z, m) and a rotation about the world axes applied to the camera's orientation
(rad), the order and units the evaluation and the outputs use.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from feature_localizer.core.map_view import MapView
from feature_localizer.core.rigid_transform import FloatArray, RigidTransform


def ground_points(map_view: MapView, map_xy: FloatArray) -> FloatArray:
    """World points (shape (N, 3), z = 0) that the map pixels (shape (N, 2)) see."""
    K = map_view.camera.K
    rays = np.column_stack([map_xy, np.ones(len(map_xy))]) @ np.linalg.inv(K).T
    depth = map_view.plane_distance / (rays @ map_view.normal_in_camera)
    points = map_view.T_world_cam.apply(rays * depth[:, None])
    points[:, 2] = 0.0  # exactly on the plane, not within rounding of it
    return points


def refine_on_plane(T_world_cam: RigidTransform, frame_xy: FloatArray, world_xyz: FloatArray,
                    K_frame: FloatArray) -> RigidTransform:
    """Minimise the reprojection error of ground points in the frame over the camera pose.

    Parameters
    ----------
    T_world_cam : RigidTransform
        Initial pose of the frame camera.
    frame_xy : ndarray, shape (N, 2)
        Undistorted frame pixels of the points.
    world_xyz : ndarray, shape (N, 3)
        The same points in the world frame.
    K_frame : ndarray, shape (3, 3)

    Returns
    -------
    RigidTransform
        The refined ``T_world_cam``.

    """
    T_cam_world = T_world_cam.inverse()
    rvec_init, _ = cv2.Rodrigues(T_cam_world.R)
    tvec_init = T_cam_world.t.reshape(3, 1).copy()
    rvec, tvec = cv2.solvePnPRefineLM(world_xyz.astype(np.float64),
                                      frame_xy.astype(np.float64), K_frame, np.zeros(4),
                                      rvec_init, tvec_init)
    R_cam_world, _ = cv2.Rodrigues(rvec)
    return RigidTransform(np.asarray(R_cam_world, np.float64),
                          np.asarray(tvec, np.float64).reshape(3)).inverse()


@dataclass(frozen=True)
class PoseCovariance:
    """Uncertainty of a refined pose: covariance and the residuals it was scaled by.

    Attributes
    ----------
    covariance : ndarray, shape (6, 6)
        World x, y, z of the camera (m), then rotation about world x, y, z (rad); m², rad².
    rms_px : float
        Root mean square reprojection residual of the points (pixels).
    points : int
        Points the refinement used.

    """

    covariance: FloatArray
    rms_px: float
    points: int

    @property
    def position_sigma_m(self) -> FloatArray:
        """Standard deviations of world x, y, z (m)."""
        return np.sqrt(np.clip(np.diag(self.covariance)[:3], 0.0, None))

    @property
    def xyz_yaw_sigmas(self) -> tuple[float, float, float, float]:
        """σ of world x, y, z (m) and of yaw, the rotation about world z (degrees)."""
        return xyz_yaw_sigmas(self.covariance)

    def scaled(self, variance_factor: float) -> PoseCovariance:
        """Return the same uncertainty with every variance times ``variance_factor``."""
        return PoseCovariance(self.covariance * variance_factor, self.rms_px, self.points)

    def plus(self, covariance: FloatArray) -> PoseCovariance:
        """Return this uncertainty with an independent error of ``covariance`` added."""
        return PoseCovariance(self.covariance + np.asarray(covariance, np.float64),
                              self.rms_px, self.points)

    @property
    def is_valid(self) -> bool:
        """Finite, symmetric and positive definite (`is_usable_covariance`)."""
        return is_usable_covariance(self.covariance)


def is_usable_covariance(covariance: FloatArray) -> bool:
    """Whether a covariance matrix is finite, symmetric and positive definite."""
    C = np.asarray(covariance, np.float64)
    # np.allclose(C, C.T, rtol=1e-9, atol=1e-18), written out (allclose's own checks cost
    # more than the test, twice a tracked frame)
    if not np.all(np.isfinite(C)) or not np.all(np.abs(C - C.T) <= 1e-18 + 1e-9 * np.abs(C.T)):
        return False
    return bool(np.all(np.linalg.eigvalsh(C) > 0.0))


def xyz_yaw_sigmas(covariance: FloatArray) -> tuple[float, float, float, float]:
    """σ of world x, y, z (m) and yaw (degrees) from a 6×6 pose covariance of this module."""
    diagonal = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    return (float(diagonal[0]), float(diagonal[1]), float(diagonal[2]),
            float(np.degrees(diagonal[5])))


def reprojection_residuals(T_world_cam: RigidTransform, frame_xy: FloatArray,
                           world_xyz: FloatArray, K_frame: FloatArray) -> FloatArray:
    """Projected minus observed frame pixels of the world points, flattened (2N,)."""
    T_cam_world = T_world_cam.inverse()
    rvec, _ = cv2.Rodrigues(T_cam_world.R)
    projected, _ = cv2.projectPoints(world_xyz.astype(np.float64), rvec,
                                     T_cam_world.t.reshape(3, 1), K_frame, np.zeros(4))
    return np.asarray((projected.reshape(-1, 2) - frame_xy).reshape(-1), np.float64)


def pose_covariance(T_world_cam: RigidTransform, frame_xy: FloatArray, world_xyz: FloatArray,
                    K_frame: FloatArray) -> PoseCovariance:
    """Covariance of the pose that `refine_on_plane` returned (module docstring).

    With fewer than four points (2N − 6 < 2 degrees of freedom) or a singular problem, the
    covariance is not finite (`PoseCovariance.is_valid` is False).
    """
    residuals = reprojection_residuals(T_world_cam, frame_xy, world_xyz, K_frame)
    n = len(frame_xy)
    jacobian = reprojection_jacobian(T_world_cam, world_xyz, K_frame)
    rms = float(np.sqrt(np.mean(residuals ** 2))) if n else float('nan')
    dof = 2 * n - 6
    if dof < 2:
        return PoseCovariance(np.full((6, 6), np.nan), rms, n)
    scale = float(residuals @ residuals) / dof
    try:
        information = jacobian.T @ jacobian
        covariance = scale * np.linalg.inv(information)
    except np.linalg.LinAlgError:
        covariance = np.full((6, 6), np.nan)
    return PoseCovariance((covariance + covariance.T) / 2, rms, n)


def reprojection_jacobian(T_world_cam: RigidTransform, world_xyz: FloatArray,
                          K_frame: FloatArray) -> FloatArray:
    """Jacobian (2N × 6) of `reprojection_residuals` in this module's pose parameters.

    With R, t the camera's orientation and position in the world, a world point X is at
    c = Rᵀ(X − t) in the camera and projects to (p₀/p₂, p₁/p₂), p = K c. The position moves by
    δp: ∂c/∂δp = −Rᵀ; the orientation turns to exp([δθ]×)·R: c = Rᵀ exp(−[δθ]×)(X − t), so
    ∂c/∂δθ = Rᵀ [X − t]×; and ∂u/∂c = [[1/p₂, 0, −p₀/p₂²], [0, 1/p₂, −p₁/p₂²]] K.
    """
    R, t, K = T_world_cam.R, T_world_cam.t, np.asarray(K_frame, np.float64)
    d = np.asarray(world_xyz, np.float64) - t  # (N, 3)
    KRt = K @ R.T
    p = d @ KRt.T  # K Rᵀ (X − t), one row per point
    inverse_z = 1.0 / p[:, 2:]  # (N, 1)
    # ∂u/∂c Rᵀ, row i: ((K Rᵀ)ᵢ − uᵢ (K Rᵀ)₂) / p₂, with u = p₀..₁ / p₂
    m = inverse_z[:, :, None] * (KRt[:2] - (p[:, :2] * inverse_z)[:, :, None] * KRt[2])
    jacobian = np.empty((len(d), 2, 6))
    jacobian[:, :, :3] = -m
    # a row m times [X − t]× is m × (X − t)
    dx, dy, dz = d[:, 0:1], d[:, 1:2], d[:, 2:3]
    jacobian[:, :, 3] = m[:, :, 1] * dz - m[:, :, 2] * dy
    jacobian[:, :, 4] = m[:, :, 2] * dx - m[:, :, 0] * dz
    jacobian[:, :, 5] = m[:, :, 0] * dy - m[:, :, 1] * dx
    return jacobian.reshape(-1, 6)


def attached_frame_covariance(T_world_cam: RigidTransform, covariance: FloatArray,
                              T_cam_other: RigidTransform) -> tuple[RigidTransform, FloatArray]:
    """Return pose and covariance of a frame rigidly attached to the camera (the MAV's body).

    With this module's perturbation (position + δp, orientation exp([δθ]×)·R, δθ about the world
    axes), the attached frame at ``T_world_cam · T_cam_other`` moves by δp − [r]× δθ with
    r = R·t_cam_other, and turns by the same δθ: Σ' = J Σ Jᵀ, J = [[I, −[r]×], [0, I]].
    """
    r = T_world_cam.R @ T_cam_other.t
    skew = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    J = np.eye(6)
    J[:3, 3:] = -skew
    moved = J @ covariance @ J.T
    return T_world_cam @ T_cam_other, (moved + moved.T) / 2
