"""Velocity from successive fixes: exact on known motion, its covariance by Monte Carlo."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from feature_localizer.core.fix_velocity import FixVelocity, twist_between
from feature_localizer.core.rigid_transform import RigidTransform


def pose(t, yaw_rate=0.5, velocity=(0.3, -0.1, 0.05)):
    """Constant velocity in the world and a constant turn about world z."""
    R = cv2.Rodrigues(np.array([0.0, 0.0, yaw_rate * t]))[0] @ np.diag([1.0, -1.0, -1.0])
    return RigidTransform(R, np.array([1.0, 2.0, 3.0]) + np.array(velocity) * t)


def test_constant_motion_gives_its_velocity_in_the_moving_frames_axes():
    T1, T2 = pose(1.0), pose(1.1)
    twist = twist_between(1.0, T1, np.eye(6), 1.1, T2, np.eye(6))
    assert twist.interval_s == pytest.approx(0.1)
    np.testing.assert_allclose(T2.R @ twist.linear, [0.3, -0.1, 0.05], atol=1e-9)
    np.testing.assert_allclose(T2.R @ twist.angular, [0.0, 0.0, 0.5], atol=1e-9)


def test_the_twist_covariance_describes_the_scatter_of_velocities_from_noisy_fixes():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(6, 6)) * 1e-3
    covariance = A @ A.T + np.eye(6) * 1e-7
    root = np.linalg.cholesky(covariance)
    T1, T2 = pose(0.0), pose(0.05)

    def noisy(T):
        d = root @ rng.normal(size=6)
        return RigidTransform(cv2.Rodrigues(d[3:])[0] @ T.R, T.t + d[:3])

    truth = twist_between(0.0, T1, covariance, 0.05, T2, covariance)
    samples = np.array([np.concatenate([(t := twist_between(0.0, noisy(T1), covariance, 0.05,
                                                            noisy(T2), covariance)).linear,
                                        t.angular]) for _ in range(4000)])
    predicted = truth.covariance
    np.testing.assert_allclose(np.cov(samples.T).diagonal(), predicted.diagonal(), rtol=0.1)
    np.testing.assert_allclose(samples.mean(axis=0),
                               np.concatenate([truth.linear, truth.angular]),
                               atol=3 * np.sqrt(predicted.diagonal().max() / 4000))


def test_no_velocity_without_a_recent_earlier_fix():
    velocity = FixVelocity(max_gap_s=0.2)
    C = np.eye(6)
    assert velocity.update(1.0, pose(1.0), C) is None        # the first fix
    assert velocity.update(1.05, pose(1.05), C) is not None
    assert velocity.update(1.5, pose(1.5), C) is None        # 0.45 s after the last
    assert velocity.update(1.4, pose(1.4), C) is None        # a stamp from the past
    assert velocity.update(1.45, pose(1.45), C) is not None  # goes on from the last one
    with pytest.raises(ValueError, match='max_gap_s'):
        FixVelocity(0.0)
    with pytest.raises(ValueError, match='time order'):
        twist_between(1.0, pose(1.0), C, 1.0, pose(1.0), C)
