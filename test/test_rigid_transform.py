"""Rigid transforms and quaternions against rotations whose matrices are known exactly."""

import math

import numpy as np
import pytest

from feature_localizer.core.rigid_transform import (
    matrix_to_quat_xyzw,
    nearest_rotation,
    quat_xyzw_to_matrix,
    RigidTransform,
)


def random_rotations(count: int, seed: int = 7) -> np.ndarray:
    """Uniform random rotations (QR of Gaussian matrices, sign-fixed to det +1)."""
    rng = np.random.default_rng(seed)
    rotations = []
    for _ in range(count):
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        q = q @ np.diag(np.sign(np.diag(r)))
        if np.linalg.det(q) < 0:
            q[:, 0] = -q[:, 0]
        rotations.append(q)
    return np.array(rotations)


def test_quaternion_of_a_quarter_turn_about_z_is_the_known_matrix():
    half = math.radians(90) / 2
    R = quat_xyzw_to_matrix([0.0, 0.0, math.sin(half), math.cos(half)])
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


def test_half_turn_about_x_gives_the_known_quaternion():
    # trace -1: the w component vanishes, Shepperd's method must take the x branch
    q = matrix_to_quat_xyzw([[1, 0, 0], [0, -1, 0], [0, 0, -1]])
    np.testing.assert_allclose(np.abs(q), [1, 0, 0, 0], atol=1e-15)


@pytest.mark.parametrize('axis', range(3))
def test_near_half_turns_take_each_branch_and_come_back(axis):
    """Every one of Shepperd's four branches: 179 degrees about x, y and z, and a small turn."""
    for angle in (math.radians(179.0), math.radians(3.0)):
        quat = np.zeros(4)
        quat[axis], quat[3] = math.sin(angle / 2), math.cos(angle / 2)
        q = matrix_to_quat_xyzw(quat_xyzw_to_matrix(quat))
        np.testing.assert_allclose(q, quat, atol=1e-14)


def test_a_measured_pose_has_an_exact_rotation_without_projection():
    """No projection onto SO(3) is needed: a normalised quaternion's matrix is one."""
    rng = np.random.default_rng(5)
    for quat in rng.normal(size=(50, 4)):
        quat /= np.linalg.norm(quat)
        noisy = np.float32(quat).astype(np.float64)  # unit only to float32 rounding
        T = RigidTransform.from_measured_pose([0.5, -1.0, 2.0], noisy)
        np.testing.assert_allclose(T.R.T @ T.R, np.eye(3), atol=1e-15)
        assert math.isclose(np.linalg.det(T.R), 1.0, abs_tol=1e-15)
        np.testing.assert_allclose(T.R, nearest_rotation(T.R), atol=1e-15)
        np.testing.assert_allclose(T.R, quat_xyzw_to_matrix(quat), atol=1e-7)
        np.testing.assert_array_equal(T.t, [0.5, -1.0, 2.0])


@pytest.mark.parametrize('index', range(40))
def test_matrix_quaternion_round_trip_recovers_random_rotations(index):
    R = random_rotations(40)[index]
    q = matrix_to_quat_xyzw(R)
    assert q[3] >= 0 and math.isclose(np.linalg.norm(q), 1.0, abs_tol=1e-12)
    np.testing.assert_allclose(quat_xyzw_to_matrix(q), R, atol=1e-12)


def test_unnormalised_quaternion_is_normalised_and_zero_refused():
    np.testing.assert_allclose(quat_xyzw_to_matrix([0, 0, 0, 5]), np.eye(3))
    with pytest.raises(ValueError, match='not a rotation quaternion'):
        quat_xyzw_to_matrix([0, 0, 0, 0])
    with pytest.raises(ValueError):
        quat_xyzw_to_matrix([math.nan, 0, 0, 1])


@pytest.mark.parametrize(('position', 'quat', 'complaint'), [
    ([math.nan, 0, 1], [0, 0, 0, 1], 'non-finite'),
    ([0, 0, math.inf], [0, 0, 0, 1], 'non-finite'),
    ([0, 0, 1], [0, 0, 0, 0], 'norm 0'),
    ([0, 0, 1], [0, 0, 0, 1e-300], 'norm 1e-300'),
    ([0, 0, 1], [0, 0, 3.0, 0], 'norm 3'),
    ([0, 0, 1], [0.5, 0.5, 0.5, 0.6], 'norm 1.05'),
])
def test_a_measured_pose_that_is_broken_is_refused_saying_why(position, quat, complaint):
    """The one check every reader of mocap and pose messages applies.

    Before the fix, 1e-300 passed the nodes' own test for an exactly zero quaternion and then
    failed deep inside, killing the node.
    """
    with pytest.raises(ValueError, match=complaint):
        RigidTransform.from_measured_pose(position, quat)


def test_a_measured_pose_rounded_to_float32_is_taken():
    q = np.float32([0.1, -0.5, 0.3, 0.806226]).astype(np.float64)
    T = RigidTransform.from_measured_pose([1, 2, 3], q)
    np.testing.assert_allclose(T.quat_xyzw, q / np.linalg.norm(q), atol=1e-9)


def test_composition_and_inverse_follow_the_frame_naming_rule():
    R_ab, R_bc = random_rotations(2, seed=3)
    T_a_b = RigidTransform(R_ab, np.array([1.0, -2.0, 0.5]))
    T_b_c = RigidTransform(R_bc, np.array([0.0, 3.0, -1.0]))
    X_c = np.array([[0.3, 0.2, 5.0], [-1.0, 4.0, 2.0]])
    X_a = T_a_b.apply(T_b_c.apply(X_c))
    np.testing.assert_allclose((T_a_b @ T_b_c).apply(X_c), X_a, atol=1e-12)
    np.testing.assert_allclose((T_a_b @ T_b_c).inverse().apply(X_a), X_c, atol=1e-12)
    np.testing.assert_allclose((T_a_b @ T_a_b.inverse()).as_matrix(), np.eye(4), atol=1e-12)


def test_matrix_form_round_trips_and_bad_last_row_is_refused():
    T = RigidTransform(random_rotations(1)[0], np.array([4.0, 5.0, 6.0]))
    np.testing.assert_allclose(RigidTransform.from_matrix(T.as_matrix()).as_matrix(),
                               T.as_matrix(), atol=1e-12)
    bad = T.as_matrix()
    bad[3, 0] = 0.1
    with pytest.raises(ValueError, match=r'last row'):
        RigidTransform.from_matrix(bad)


def test_rounded_rotation_is_projected_and_a_reflection_or_shear_refused():
    R = np.round(random_rotations(1, seed=11)[0], 6)
    exact = nearest_rotation(R)
    np.testing.assert_allclose(exact.T @ exact, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(exact, R, atol=1e-5)
    with pytest.raises(ValueError, match='reflection'):
        nearest_rotation(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match='not orthonormal'):
        nearest_rotation([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
