"""Our SURF and upright SURF on real orthophoto texture under exactly known transformations.

Each pair is a 752×480 view of the NEON orthophoto and a second view of the same ground
rotated, zoomed or relit about the view's centre, rendered from the full orthophoto so both
views are filled with real texture; the homography between them is known exactly. SURF plus
Lowe's ratio test plus robust estimation (MAGSAC++) must recover it (mean transfer error of the
view's corners).
"""

import math

import cv2
import numpy as np
import pytest

from feature_localizer.core.features import create_feature_algorithm
from feature_localizer.core.footprint import apply_homography, frame_corners
from feature_localizer.core.homography import estimate_homography, HomographyConfig
from feature_localizer.core.matching import DescriptorMatcher
from feature_localizer.core.surf import filter_sizes, SURF
from feature_localizer.sample_data import sample_path

SIZE = (752, 480)
CENTRE_IN_TEXTURE = (1150.0, 1236.0)


def view(texture, H_view_to_texture):
    return cv2.warpPerspective(texture, H_view_to_texture, SIZE,
                               flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)


def similarity_about_centre(angle_deg=0.0, zoom=1.0):
    """Homography of the second view's pixels to the first's (rotation, zoom about centre)."""
    cx, cy = (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    to_centre = np.array([[1, 0, -cx], [0, 1, -cy], [0, 0, 1.0]])
    rotate = np.array([[c / zoom, -s / zoom, 0], [s / zoom, c / zoom, 0], [0, 0, 1.0]])
    return np.linalg.inv(to_centre) @ rotate @ to_centre


@pytest.fixture(scope='module')
def base(forest_texture):
    """First view: texture pixels around CENTRE_IN_TEXTURE, 1:1."""
    H = np.array([[1, 0, CENTRE_IN_TEXTURE[0] - (SIZE[0] - 1) / 2],
                  [0, 1, CENTRE_IN_TEXTURE[1] - (SIZE[1] - 1) / 2], [0, 0, 1.0]])
    return forest_texture.image, H


def pair(base, angle_deg=0.0, zoom=1.0):
    """The first view, a second view, and H mapping first-view pixels to second-view pixels."""
    texture, H_first = base
    H_second_to_first = similarity_about_centre(angle_deg, zoom)
    first = view(texture, H_first)
    second = view(texture, H_first @ H_second_to_first)
    return first, second, np.linalg.inv(H_second_to_first)


def recover(algorithm_name, first, second, **params):
    algorithm = create_feature_algorithm(algorithm_name, **params)
    a, b = algorithm.detect_and_compute(first), algorithm.detect_and_compute(second)
    matcher = DescriptorMatcher(algorithm.norm)
    matcher.set_map(b.descriptors)
    matches = matcher.match(a.descriptors)
    # MAGSAC++, the pipeline's default robust estimator: seeded per call, so results do not
    # depend on which tests ran before (OpenCV's plain RANSAC draws from a global generator)
    return estimate_homography(a.points_xy[matches.frame_idx], b.points_xy[matches.map_idx],
                               SIZE, SIZE, HomographyConfig())


def corner_error(estimate, H_true):
    if estimate.H is None:
        return math.inf
    corners = frame_corners(*SIZE)
    return float(np.linalg.norm(apply_homography(estimate.H, corners)
                                - apply_homography(H_true, corners), axis=1).mean())


def test_filter_sizes_follow_the_paper():
    assert [filter_sizes(o) for o in range(4)] == [
        [9, 15, 21, 27], [15, 27, 39, 51], [27, 51, 75, 99], [51, 99, 147, 195]]


def test_keypoints_and_descriptors_have_the_opencv_form(base):
    first, _, _ = pair(base)
    keypoints, descriptors = SURF(max_features=500).detectAndCompute(first)
    assert len(keypoints) == 500 and descriptors.shape == (500, 64)
    assert descriptors.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(descriptors, axis=1), 1.0, atol=1e-5)
    responses = [kp.response for kp in keypoints]
    assert responses == sorted(responses, reverse=True)
    assert all(0 <= kp.angle < 360 and kp.class_id in (-1, 1) and kp.size >= 9 * 0.8
               for kp in keypoints)
    assert {kp.octave for kp in keypoints} >= {0, 1}
    extended = SURF(max_features=100, extended=True).detectAndCompute(first)[1]
    assert extended.shape == (100, 128)


def blob(sigma, centre, bright=True):
    y, x = np.mgrid[0:320, 0:360]
    g = np.exp(-((x - centre[0]) ** 2 + (y - centre[1]) ** 2) / (2 * sigma ** 2))
    return (128 + (100 if bright else -100) * g).astype(np.uint8)


def test_blobs_are_found_in_place_with_scale_following_their_size_and_laplacian_sign():
    """Fast-Hessian on Gaussian blobs: found in place, scale covariant, Laplacian sign right.

    The strongest keypoint sits on the blob, its scale doubles when the blob's σ doubles, and
    the sign of the Laplacian tells bright from dark blobs.
    """
    surf = SURF(hessian_threshold=0.0001)
    found = {}
    for sigma in (3.0, 6.0):
        for bright in (True, False):
            keypoints, _ = surf.detectAndCompute(blob(sigma, (181.3, 158.6), bright))
            best = keypoints[0]
            assert best.pt == pytest.approx((181.3, 158.6), abs=0.6)
            assert best.class_id == (-1 if bright else 1)  # bright: Dxx + Dyy < 0
            found[sigma, bright] = 1.2 * best.size / 9
    for bright in (True, False):
        assert found[6.0, bright] / found[3.0, bright] == pytest.approx(2.0, rel=0.15)


@pytest.mark.parametrize('angle', range(0, 360, 15))
def test_surf_recovers_every_rotation_within_2_px(base, angle):
    first, second, H = pair(base, angle_deg=angle)
    error = corner_error(recover('SURF', first, second), H)
    assert error <= 2.0, error


@pytest.mark.parametrize('angle', [-15, 0, 15])
def test_upright_surf_recovers_small_rotations(base, angle):
    first, second, H = pair(base, angle_deg=angle)
    assert corner_error(recover('USURF', first, second), H) <= 2.0


def test_upright_surf_is_rotation_variant_and_fails_at_90_degrees(base):
    first, second, H = pair(base, angle_deg=90)
    upright = recover('USURF', first, second)
    oriented = recover('SURF', first, second)
    unrotated = recover('USURF', *pair(base)[:2])
    assert corner_error(oriented, H) <= 2.0
    assert corner_error(upright, H) > 2.0 or upright.inliers < 0.1 * unrotated.inliers


@pytest.mark.parametrize('zoom', [0.5, 2.0])
def test_surf_recovers_zoom_in_and_out(base, zoom):
    first, second, H = pair(base, zoom=zoom)
    assert corner_error(recover('SURF', first, second), H) <= 2.0


def test_descriptors_survive_gain_and_offset(base):
    first, second, H = pair(base, angle_deg=30)
    relit = np.clip(second.astype(np.float64) * 0.5 + 40, 0, 255).astype(np.uint8)
    plain = recover('SURF', first, second)
    changed = recover('SURF', first, relit)
    assert corner_error(changed, H) <= 2.0
    assert changed.inliers >= 0.8 * plain.inliers


def test_graffiti_pair_within_5_px():
    image1 = cv2.imread(str(sample_path('graf1.png')), cv2.IMREAD_GRAYSCALE)
    image3 = cv2.imread(str(sample_path('graf3.png')), cv2.IMREAD_GRAYSCALE)
    storage = cv2.FileStorage(str(sample_path('H1to3p.xml')), cv2.FILE_STORAGE_READ)
    H_true = storage.getNode('H13').mat()
    storage.release()
    surf = create_feature_algorithm('SURF', max_features=0)
    a, b = surf.detect_and_compute(image1), surf.detect_and_compute(image3)
    matcher = DescriptorMatcher(surf.norm)
    matcher.set_map(b.descriptors)
    matches = matcher.match(a.descriptors)
    estimate = estimate_homography(a.points_xy[matches.frame_idx], b.points_xy[matches.map_idx],
                                   (800, 640), (800, 640))
    corners = frame_corners(800, 640)
    error = np.linalg.norm(apply_homography(estimate.H, corners)
                           - apply_homography(H_true, corners), axis=1)
    assert error.mean() <= 5.0, error
