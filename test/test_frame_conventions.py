"""ROS (FLU body, z-up world) to MAVLink (FRD body, z-down local frame), pose and covariance."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from feature_localizer.core.frame_conventions import (
    covariance_to_mavlink,
    euler_covariance,
    euler_zyx,
    pose_to_mavlink,
    upper_triangle,
)
from feature_localizer.core.rigid_transform import RigidTransform


def yawed(yaw_rad: float, position) -> RigidTransform:
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return RigidTransform(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), np.array(position))


def test_a_level_body_turned_left_is_turned_right_in_frd_and_above_ground_is_negative_z():
    T = pose_to_mavlink(yawed(np.radians(30), [1.0, 2.0, 3.0]), 'local_frd')
    assert np.allclose(T.t, [1.0, -2.0, -3.0])
    roll, pitch, yaw = euler_zyx(T.R)
    assert np.allclose([roll, pitch, np.degrees(yaw)], [0.0, 0.0, -30.0], atol=1e-12)
    # the body's forward axis points the same way in both conventions
    forward_ros = yawed(np.radians(30), [0, 0, 0]).R @ [1, 0, 0]
    assert np.allclose(T.R @ [1, 0, 0], forward_ros * [1, -1, -1])


def test_in_ned_an_east_facing_body_has_yaw_90_and_east_is_y():
    T = pose_to_mavlink(yawed(0.0, [5.0, 7.0, 2.0]), 'local_ned')  # ENU: facing east
    assert np.allclose(T.t, [7.0, 5.0, -2.0])  # north 7, east 5, down -2
    assert np.degrees(euler_zyx(T.R)[2]) == pytest.approx(90.0)


def test_quaternion_w_x_y_z_becomes_w_x_minus_y_minus_z_in_local_frd():
    rng = np.random.default_rng(2)
    for _ in range(5):
        R = cv2.Rodrigues(rng.normal(size=3))[0]
        T = RigidTransform(R, rng.normal(size=3))
        x, y, z, w = T.quat_xyzw
        fx, fy, fz, fw = pose_to_mavlink(T, 'local_frd').quat_xyzw
        sign = 1.0 if fw * w > 0 else -1.0
        assert np.allclose(sign * np.array([fw, fx, fy, fz]), [w, x, -y, -z])


def test_covariance_follows_the_frame_change_and_euler_angles():
    """Sampled perturbations, converted, scatter as the converted covariance says."""
    rng = np.random.default_rng(4)
    T = RigidTransform(cv2.Rodrigues(np.array([0.1, -0.2, 0.7]))[0], np.array([1.0, 2.0, 3.0]))
    A = rng.normal(size=(6, 6))
    covariance = (A @ A.T + np.eye(6)) * 1e-5
    T_mav = pose_to_mavlink(T, 'local_frd')
    expected = euler_covariance(T_mav.R, covariance_to_mavlink(covariance, 'local_frd'))
    reference = np.array([*T_mav.t, *euler_zyx(T_mav.R)])
    samples = []
    for delta in rng.multivariate_normal(np.zeros(6), covariance, 20000):
        turn = cv2.Rodrigues(delta[3:].reshape(3, 1))[0]
        moved = pose_to_mavlink(RigidTransform(turn @ T.R, T.t + delta[:3]), 'local_frd')
        samples.append(np.array([*moved.t, *euler_zyx(moved.R)]) - reference)
    np.testing.assert_allclose(np.cov(np.array(samples).T), expected,
                               atol=0.05 * np.abs(expected).max())


def test_gimbal_lock_is_refused_and_the_triangle_is_mavlinks():
    up = RigidTransform(cv2.Rodrigues(np.array([0.0, np.pi / 2, 0.0]))[0], np.zeros(3))
    with pytest.raises(ValueError, match='pitch'):
        euler_covariance(up.R, np.eye(6))
    matrix = np.arange(36.0).reshape(6, 6)
    triangle = upper_triangle(matrix)
    assert len(triangle) == 21 and triangle[:6] == [0, 1, 2, 3, 4, 5]
    assert triangle[6:11] == [7, 8, 9, 10, 11] and triangle[-1] == 35
