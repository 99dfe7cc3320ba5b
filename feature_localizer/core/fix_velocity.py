"""Velocity from successive fixes, with its covariance, for ``nav_msgs/Odometry``.

Two localized frames at t₁ < t₂ give the mean velocity between them: linear v = (p₂ − p₁)/Δt
and angular ω = log(R₂ R₁ᵀ)/Δt (both in the world frame), each fix's error independent of the
other's (every frame is matched against the map afresh, so no error is shared). With this
package's pose perturbation (position + δp, orientation exp([δθ]×)·R, δθ about the world axes;
`pose_refinement`), the world twist's covariance is (Σ₁ + Σ₂)/Δt² to first order.
``nav_msgs/Odometry`` wants the twist in its ``child_frame_id`` (the moving frame's own axes):
v_b = Rᵀ v, ω_b = Rᵀ ω with R the second fix's orientation, and Σ_b = A Σ Aᵀ, A = diag(Rᵀ, Rᵀ).

The velocity is the mean over Δt, stamped at the later fix; no velocity is given across a gap
longer than ``max_gap_s`` (a failed frame in between, or a dropped one), where the mean
would describe a stretch of flight the fixes did not see.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from feature_localizer.core.rigid_transform import (
    FloatArray,
    RigidTransform,
    world_rotation_vector,
)


@dataclass(frozen=True)
class Twist:
    """Velocity of a moving frame in its own axes, and its 6×6 covariance.

    Attributes
    ----------
    linear : ndarray, shape (3,)
        m/s along the frame's x, y, z.
    angular : ndarray, shape (3,)
        rad/s about the frame's x, y, z.
    covariance : ndarray, shape (6, 6)
        Of (linear, angular); (m/s)², (rad/s)².
    interval_s : float
        Time between the two fixes it was computed from.

    """

    linear: FloatArray
    angular: FloatArray
    covariance: FloatArray
    interval_s: float


def angular_velocity_world(R_1: FloatArray, R_2: FloatArray, dt: float) -> FloatArray:
    """Mean angular velocity (rad/s, world axes) turning ``R_1`` into ``R_2`` in ``dt``.

    ω = log(R₂ R₁ᵀ)/Δt (module docstring).
    """
    return world_rotation_vector(R_1, R_2) / dt


def twist_between(stamp_1: float, T_1: RigidTransform, covariance_1: FloatArray,
                  stamp_2: float, T_2: RigidTransform, covariance_2: FloatArray) -> Twist:
    """Mean velocity from fix 1 to fix 2 in fix 2's axes (module docstring).

    Raises
    ------
    ValueError
        If ``stamp_2`` is not after ``stamp_1``.

    """
    dt = stamp_2 - stamp_1
    if not dt > 0.0:
        raise ValueError(f'fixes must be in time order, got Δt = {dt:g} s')
    linear_world = (T_2.t - T_1.t) / dt
    angular_world = angular_velocity_world(T_1.R, T_2.R, dt)
    R_t = T_2.R.T
    A = np.zeros((6, 6))
    A[:3, :3] = A[3:, 3:] = R_t
    covariance = A @ ((np.asarray(covariance_1) + np.asarray(covariance_2)) / dt ** 2) @ A.T
    return Twist(R_t @ linear_world, R_t @ angular_world, (covariance + covariance.T) / 2, dt)


class FixVelocity:
    """The twist of each fix from the fix before it, if that one is recent enough.

    Parameters
    ----------
    max_gap_s : float
        Longest time between two fixes that still gives a velocity.

    """

    def __init__(self, max_gap_s: float) -> None:
        if not max_gap_s > 0.0:
            raise ValueError(f'max_gap_s must be positive, got {max_gap_s:g}')
        self.max_gap_s = max_gap_s
        self._last: tuple[float, RigidTransform, FloatArray] | None = None

    def update(self, stamp: float, T: RigidTransform, covariance: FloatArray) -> Twist | None:
        """Take the next fix; return its twist, or None after a gap, a reset or none before.

        A fix not after the last one (a stamp repeated or from the past: a replay that
        restarted) starts again from it.
        """
        last, self._last = self._last, (stamp, T, np.asarray(covariance, np.float64))
        if last is None or not 0.0 < stamp - last[0] <= self.max_gap_s:
            return None
        return twist_between(*last, stamp, T, covariance)

