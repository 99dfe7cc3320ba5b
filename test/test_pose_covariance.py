"""The refined pose's covariance describes its errors: Monte Carlo against known ground truth.

A camera of known pose sees known points of the ground plane; their pixels get Gaussian noise,
the pose is refined from a perturbed start, and its covariance is computed from the same
residuals. Over many trials the errors must scatter as the covariances say: per-axis standard
deviations as predicted, mean position NEES near 3 (3 degrees of freedom), about 95 % of the
errors inside the 95 % ellipsoid.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from feature_localizer.core.pose_refinement import (
    pose_covariance,
    PoseCovariance,
    refine_on_plane,
    reprojection_jacobian,
    reprojection_residuals,
)
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.evaluation.criteria import CHI2_3DOF_95

K = np.array([[400.0, 0.0, 320.0], [0.0, 400.0, 240.0], [0.0, 0.0, 1.0]])


def scene(rng, points=80, tilt=0.05):
    """A camera 10 m above the ground, slightly tilted, and the ground points it sees."""
    R = cv2.Rodrigues(np.array([np.pi + tilt, 0.03, 0.2]))[0]
    T_world_cam = RigidTransform(R, np.array([1.0, -2.0, 10.0]))
    world = np.column_stack([rng.uniform(-6, 6, points), rng.uniform(-5, 5, points),
                             np.zeros(points)])
    in_camera = T_world_cam.inverse().apply(world)
    pixels = in_camera @ K.T
    pixels = pixels[:, :2] / pixels[:, 2:]
    seen = ((pixels[:, 0] > 0) & (pixels[:, 0] < 640) & (pixels[:, 1] > 0)
            & (pixels[:, 1] < 480) & (in_camera[:, 2] > 0))
    return T_world_cam, world[seen], pixels[seen]


@pytest.mark.parametrize('noise_px', [0.3, 1.5])
def test_errors_scatter_as_the_covariance_says(noise_px):
    rng = np.random.default_rng(7)
    T_true, world, pixels = scene(rng)
    assert len(world) > 40
    errors, nees, sigmas = [], [], []
    for _ in range(300):
        noisy = pixels + rng.normal(0.0, noise_px, pixels.shape)
        start = RigidTransform(T_true.R, T_true.t + rng.normal(0.0, 0.05, 3))
        T = refine_on_plane(start, noisy, world, K)
        fit = pose_covariance(T, noisy, world, K)
        assert fit.is_valid and fit.points == len(world)
        assert fit.rms_px == pytest.approx(noise_px, rel=0.3)
        error = T.t - T_true.t
        errors.append(error)
        sigmas.append(fit.position_sigma_m)
        nees.append(float(error @ np.linalg.solve(fit.covariance[:3, :3], error)))
    empirical = np.std(errors, axis=0)
    predicted = np.mean(sigmas, axis=0)
    np.testing.assert_allclose(empirical, predicted, rtol=0.2)
    assert 2.4 < np.mean(nees) < 3.6
    assert 0.91 < np.mean(np.array(nees) <= CHI2_3DOF_95) < 0.99


def test_the_jacobian_is_the_residuals_derivative_in_world_position_and_world_axis_turns():
    """Central differences of the residuals: position + δp, orientation exp([δθ]×)·R."""
    rng = np.random.default_rng(3)
    T, world, pixels = scene(rng, tilt=0.3)
    step = 1e-6
    numerical = np.empty((2 * len(world), 6))
    for k in range(6):
        moved = []
        for sign in (1.0, -1.0):
            delta = np.zeros(6)
            delta[k] = sign * step
            turn = cv2.Rodrigues(delta[3:].reshape(3, 1))[0]
            moved.append(reprojection_residuals(RigidTransform(turn @ T.R, T.t + delta[:3]),
                                                pixels, world, K))
        numerical[:, k] = (moved[0] - moved[1]) / (2 * step)
    analytic = reprojection_jacobian(T, world, K)
    assert analytic.shape == numerical.shape
    np.testing.assert_allclose(analytic, numerical, rtol=1e-5, atol=1e-4)


def test_rotation_block_is_about_the_world_axes_in_radians():
    """Yaw (about world z) errors scatter as the covariance's last diagonal entry says."""
    rng = np.random.default_rng(11)
    T_true, world, pixels = scene(rng)
    yaw_errors, yaw_sigmas = [], []
    for _ in range(300):
        noisy = pixels + rng.normal(0.0, 1.0, pixels.shape)
        T = refine_on_plane(T_true, noisy, world, K)
        fit = pose_covariance(T, noisy, world, K)
        rotation = T.R @ T_true.R.T  # world-frame rotation from the truth to the estimate
        yaw_errors.append(cv2.Rodrigues(rotation)[0].reshape(3)[2])
        yaw_sigmas.append(np.sqrt(fit.covariance[5, 5]))
    assert np.std(yaw_errors) == pytest.approx(np.mean(yaw_sigmas), rel=0.2)


def test_fewer_points_than_the_pose_needs_give_no_valid_covariance():
    rng = np.random.default_rng(3)
    T_true, world, pixels = scene(rng)
    fit = pose_covariance(T_true, pixels[:3], world[:3], K)
    assert not fit.is_valid


def test_a_covariance_that_is_not_positive_definite_is_not_valid():
    indefinite = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, -1e-9])
    assert not PoseCovariance(indefinite, 0.5, 20).is_valid
    assert not PoseCovariance(np.full((6, 6), np.nan), 0.5, 20).is_valid
    assert PoseCovariance(np.eye(6) * 1e-6, 0.5, 20).is_valid


def test_the_body_pose_covariance_is_the_camera_one_carried_through_the_mount():
    """Sampled camera poses, moved to the body, scatter as the transformed covariance says."""
    from feature_localizer.core.pose_refinement import attached_frame_covariance

    rng = np.random.default_rng(5)
    T_world_cam = RigidTransform(cv2.Rodrigues(np.array([np.pi, 0.1, 0.4]))[0],
                                 np.array([0.5, 1.0, 2.0]))
    T_cam_body = RigidTransform(cv2.Rodrigues(np.array([0.0, 0.0, np.pi / 2]))[0],
                                np.array([0.05, -0.12, -0.30]))
    A = rng.normal(size=(6, 6))
    covariance = (A @ A.T + np.eye(6)) * 1e-4
    T_world_body, expected = attached_frame_covariance(T_world_cam, covariance, T_cam_body)
    assert np.allclose((T_world_cam @ T_cam_body).as_matrix(), T_world_body.as_matrix())
    offsets = []
    for delta in rng.multivariate_normal(np.zeros(6), covariance, 20000):
        turn = cv2.Rodrigues(delta[3:].reshape(3, 1))[0]
        camera = RigidTransform(turn @ T_world_cam.R, T_world_cam.t + delta[:3])
        body = camera @ T_cam_body
        rotation = cv2.Rodrigues(body.R @ T_world_body.R.T)[0].reshape(3)
        offsets.append(np.concatenate([body.t - T_world_body.t, rotation]))
    empirical = np.cov(np.array(offsets).T)
    np.testing.assert_allclose(empirical, expected, atol=0.05 * np.abs(expected).max())
    # not the camera's: the lever arm of the mount moves the position with every turn
    assert not np.allclose(expected[:3, :3], covariance[:3, :3], rtol=0.05)
