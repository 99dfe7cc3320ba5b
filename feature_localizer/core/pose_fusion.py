"""Two independent estimates of one camera pose, fused by their covariances.

The estimates are Gaussian about their poses in flight mode's convention (`pose_refinement`):
position in world metres, and a rotation about the world axes applied on the left
(``R = exp([φ]×) · R̂``). Their information-weighted mean is taken in that tangent space about
the first estimate, to first order (one Gauss–Newton step, exact for the position; the two
agree to within the gate, so the rotation's linearisation holds): offset ``K·δ`` with
``K = C_a (C_a + C_b)⁻¹`` and covariance ``(C_a⁻¹ + C_b⁻¹)⁻¹``, where ``δ`` is the second
estimate's offset from the first. This is the fusion of pose estimates on SE(3) of Barfoot and
Furgale, "Associating Uncertainty With Three-Dimensional Poses for Use in Estimation
Problems" (IEEE Transactions on Robotics 30(3), 2014), in its first-order form.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from feature_localizer.core.rigid_transform import (
    FloatArray,
    RigidTransform,
    world_rotation_vector,
)

#: χ² with 6 degrees of freedom at 99.9 %: two estimates further apart than this are not of
#: one pose as their covariances state it, and are not fused.
CHI2_6DOF_999 = 22.458


@dataclass(frozen=True)
class FusedPose:
    """The fused pose, its covariance, and how far apart the two were (squared Mahalanobis)."""

    T_world_cam: RigidTransform
    covariance: FloatArray
    distance: float

    @property
    def consistent(self) -> bool:
        """Whether the two estimates agreed (`CHI2_6DOF_999`)."""
        return self.distance <= CHI2_6DOF_999


def fused_pose(T_a: RigidTransform, C_a: FloatArray, T_b: RigidTransform, C_b: FloatArray
               ) -> FusedPose:
    """Fuse two independent estimates of one pose, each with its 6×6 covariance.

    Raises
    ------
    numpy.linalg.LinAlgError
        If the summed covariance is singular (neither estimate states an uncertainty).

    """
    C_a, C_b = np.asarray(C_a, np.float64), np.asarray(C_b, np.float64)
    offset = np.concatenate([T_b.t - T_a.t, world_rotation_vector(T_a.R, T_b.R)])
    total = C_a + C_b
    gain = np.linalg.solve(total, C_a).T  # C_a · total⁻¹ (both symmetric)
    step = gain @ offset
    turn, _ = cv2.Rodrigues(step[3:].reshape(3, 1))
    covariance = C_a - gain @ C_a
    T = RigidTransform.from_rotation_translation(turn @ T_a.R, T_a.t + step[:3])
    return FusedPose(T, 0.5 * (covariance + covariance.T),
                     float(offset @ np.linalg.solve(total, offset)))
