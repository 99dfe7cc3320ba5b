"""Homography decomposition round trips: random plane and motion -> H -> the true solution."""

import math

import numpy as np
import pytest

from feature_localizer.core.decomposition import (
    choose,
    decompose,
    normalised_homography,
    PlaneMotion,
    visible_fraction,
)

K_FRAME = np.array([[458.654, 0, 367.215], [0, 457.296, 248.375], [0, 0, 1]])
K_MAP = np.array([[600.0, 0, 640.0], [0, 600.0, 480.0], [0, 0, 1]])


def rotation(axis, angle_rad):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    x = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle_rad) * x + (1 - math.cos(angle_rad)) * x @ x


def random_scene(rng):
    """Make a plane in front of the map camera and a frame camera on its side looking at it."""
    normal = rotation(rng.normal(size=3), rng.uniform(0, math.radians(30))) @ [0, 0, 1.0]
    d = rng.uniform(0.5, 3.0)
    R = rotation(rng.normal(size=3), rng.uniform(0, math.radians(40)))  # R_frame_map
    centre = rng.uniform(-0.4, 0.4, size=3) * d  # frame camera in the map frame
    T = -R @ centre
    m = rng.uniform(-0.5, 0.5, size=(200, 2))
    rays = np.column_stack([m, np.ones(len(m))])
    X_map = rays * (d / (rays @ normal))[:, None]
    X_frame = X_map @ R.T + T
    keep = X_frame[:, 2] > 0.05
    G = R + np.outer(T / d, normal)
    H = K_MAP @ np.linalg.inv(G) @ np.linalg.inv(K_FRAME)
    return H, PlaneMotion(R, T / d, normal), m[keep], d


def angle_between_rotations_deg(A, B):
    return math.degrees(math.acos(np.clip((np.trace(A @ B.T) - 1) / 2, -1, 1)))


@pytest.mark.parametrize('seed', range(60))
def test_true_solution_is_selected_and_recovered_exactly(seed):
    H, truth, m, _ = random_scene(np.random.default_rng(seed))
    candidates = decompose(normalised_homography(H, K_FRAME, K_MAP))
    assert len(candidates) in (2, 4)
    choice = choose(candidates, m, expected_normal=truth.normal)
    assert choice.failure is None and choice.rule in ('only_visible', 'normal_prior')
    chosen = choice.motion
    assert angle_between_rotations_deg(chosen.R, truth.R) < 0.01
    np.testing.assert_allclose(chosen.t_over_d, truth.t_over_d, atol=1e-6)
    np.testing.assert_allclose(chosen.normal, truth.normal, atol=1e-6)


def test_metric_pose_of_the_frame_camera_uses_the_plane_distance():
    H, truth, m, d = random_scene(np.random.default_rng(100))
    chosen = choose(decompose(normalised_homography(H, K_FRAME, K_MAP)), m, truth.normal).motion
    T_map_frame = chosen.T_map_frame(d)
    expected_centre = -truth.R.T @ (truth.t_over_d * d)
    np.testing.assert_allclose(T_map_frame.t, expected_centre, atol=1e-6 * d)
    assert angle_between_rotations_deg(T_map_frame.R, truth.R.T) < 0.01


def test_impossible_solutions_put_points_behind_a_camera():
    H, truth, m, _ = random_scene(np.random.default_rng(5))
    candidates = decompose(normalised_homography(H, K_FRAME, K_MAP))
    fractions = sorted(visible_fraction(c, m) for c in candidates)
    assert fractions[-1] == 1.0
    if len(candidates) == 4:
        assert fractions[1] < 0.5  # the sign-flipped pair sees the points behind the map camera


def test_without_a_normal_prior_the_heuristics_decide_and_say_so():
    H, truth, m, _ = random_scene(np.random.default_rng(7))
    candidates = decompose(normalised_homography(H, K_FRAME, K_MAP))
    by_tilt = choose(candidates, m)
    assert by_tilt.rule in ('only_visible', 'small_tilt')
    by_last = choose(candidates, m, previous_R=truth.R)
    if by_last.rule != 'only_visible':
        assert by_last.rule == 'last_pose'
        assert angle_between_rotations_deg(by_last.motion.R, truth.R) < 0.01


def test_a_prior_that_fits_no_solution_is_a_reported_failure():
    H, truth, m, _ = random_scene(np.random.default_rng(9))
    choice = choose(decompose(normalised_homography(H, K_FRAME, K_MAP)), m,
                    expected_normal=-truth.normal)
    if len(choice.visible) > 1:
        assert choice.motion is None and 'expected plane normal' in choice.failure
