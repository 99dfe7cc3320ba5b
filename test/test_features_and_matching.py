"""Feature algorithms by name, ratio-test matching and the homography quality gates."""

import cv2
import numpy as np
import pytest

from feature_localizer.core.features import (
    algorithm_parameters,
    create_feature_algorithm,
    known_algorithms,
    to_gray_uint8,
)
from feature_localizer.core.homography import estimate_homography, HomographyConfig
from feature_localizer.core.matching import DescriptorMatcher, MatcherConfig


@pytest.fixture(scope='module')
def crop(forest_texture):
    """A 752×480 patch of the real orthophoto."""
    return forest_texture.image[800:1280, 700:1452].copy()


@pytest.mark.parametrize('name', known_algorithms())
def test_every_algorithm_finds_and_describes_features_on_real_texture(name, crop):
    algorithm = create_feature_algorithm(name, max_features=300)
    features = algorithm.detect_and_compute(crop)
    assert 50 <= len(features) <= 301
    assert features.descriptors.shape[0] == len(features)
    expected = np.uint8 if algorithm.binary else np.float32
    assert features.descriptors.dtype == expected
    assert algorithm.norm in ((cv2.NORM_HAMMING, cv2.NORM_HAMMING2) if algorithm.binary
                              else (cv2.NORM_L2,))
    assert features.points_xy.shape == (len(features), 2)


def test_required_algorithms_and_pairs_exist():
    names = known_algorithms()
    for name in ('SIFT', 'ORB', 'AKAZE', 'BRISK', 'ORB+BEBLID', 'ORB+LATCH', 'ORB+FREAK',
                 'BRISK+FREAK'):
        assert name in names


def test_unknown_names_and_parameters_are_refused_with_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown feature algorithm 'ORB\+SIFTY'; known: SIFT"):
        create_feature_algorithm('ORB+SIFTY')
    with pytest.raises(ValueError, match='ORB has no parameter nfeatures; its parameters: '
                                         'max_features, scale_factor'):
        create_feature_algorithm('ORB', nfeatures=5)
    with pytest.raises(ValueError, match='scale_factor must be ≤ 2.0'):
        create_feature_algorithm('ORB', scale_factor=3)
    with pytest.raises(ValueError, match='n_levels must be an integer'):
        create_feature_algorithm('ORB', n_levels=2.5)
    assert 'contrast_threshold' in algorithm_parameters('SIFT')
    assert algorithm_parameters('ORB+BEBLID') == algorithm_parameters('ORB')


def test_orb_wta_k_above_two_uses_the_two_bit_hamming_norm():
    assert create_feature_algorithm('ORB').norm == cv2.NORM_HAMMING
    assert create_feature_algorithm('ORB', wta_k=3).norm == cv2.NORM_HAMMING2


def test_budget_keeps_the_strongest_keypoints(crop):
    strongest = create_feature_algorithm('AKAZE', max_features=50).detect_and_compute(crop)
    everything = create_feature_algorithm('AKAZE', max_features=0).detect_and_compute(crop)
    assert len(strongest) == 50 < len(everything)
    weakest_kept = min(kp.response for kp in strongest.keypoints)
    responses = sorted((kp.response for kp in everything.keypoints), reverse=True)
    assert weakest_kept >= responses[49] - 1e-9


def test_textureless_and_odd_images_give_empty_features_not_errors():
    flat = np.full((120, 160), 77, np.uint8)
    for name in ('SIFT', 'ORB', 'AKAZE', 'ORB+BEBLID'):
        assert len(create_feature_algorithm(name).detect_and_compute(flat)) == 0
    colour16 = np.full((10, 10, 3), 65535, np.uint16)
    assert to_gray_uint8(colour16).dtype == np.uint8 and to_gray_uint8(colour16).max() == 255


@pytest.mark.parametrize('name', ['SIFT', 'ORB'])
def test_ratio_test_and_mutual_check_on_a_known_shift(name, crop):
    algorithm = create_feature_algorithm(name, max_features=800)
    a = algorithm.detect_and_compute(crop[:, :700])
    b = algorithm.detect_and_compute(crop[:, 40:740])  # same texture, shifted 40 px
    counts = {}
    for ratio, mutual in ((0.6, False), (0.75, False), (0.75, True)):
        matcher = DescriptorMatcher(algorithm.norm, MatcherConfig(ratio=ratio, mutual=mutual))
        matcher.set_map(b.descriptors)
        matches = matcher.match(a.descriptors)
        shift = a.points_xy[matches.frame_idx] - b.points_xy[matches.map_idx]
        correct = np.linalg.norm(shift - [40, 0], axis=1) < 2
        assert correct.mean() > 0.9
        counts[ratio, mutual] = len(matches)
    assert counts[0.6, False] < counts[0.75, False]
    assert counts[0.75, True] <= counts[0.75, False]


@pytest.mark.parametrize('name', ['SIFT', 'ORB'])
def test_flann_finds_most_of_the_exact_matches(name, crop):
    algorithm = create_feature_algorithm(name, max_features=800)
    a = algorithm.detect_and_compute(crop[:, :700])
    b = algorithm.detect_and_compute(crop[:, 40:740])
    pairs = {}
    for method in ('bruteforce', 'flann'):
        matcher = DescriptorMatcher(algorithm.norm, MatcherConfig(method=method))
        matcher.set_map(b.descriptors)
        m = matcher.match(a.descriptors)
        pairs[method] = set(zip(m.frame_idx.tolist(), m.map_idx.tolist(), strict=True))
    assert len(pairs['flann'] & pairs['bruteforce']) >= 0.7 * len(pairs['bruteforce'])


@pytest.mark.parametrize('name', ['SIFT', 'ORB'])
def test_flann_matches_repeat_whatever_random_numbers_were_drawn_before(name, forest_texture,
                                                                         crop):
    """Its randomised index is seeded: a run repeats, whatever else used OpenCV's generator."""
    algorithm = create_feature_algorithm(name, max_features=8000)
    map_features = algorithm.detect_and_compute(forest_texture.image)
    frame = algorithm.detect_and_compute(crop)
    found = []
    for earlier_draws in (1, 2):
        cv2.setRNGSeed(earlier_draws)
        cv2.randu(np.zeros(earlier_draws * 1000, np.float32), 0.0, 1.0)
        matcher = DescriptorMatcher(algorithm.norm, MatcherConfig(method='flann'))
        matcher.set_map(map_features.descriptors)
        matches = matcher.match(frame.descriptors)
        found.append(list(zip(matches.frame_idx.tolist(), matches.map_idx.tolist(),
                              strict=True)))
    assert len(found[0]) > 100
    assert found[0] == found[1]


@pytest.mark.parametrize('name', ['SIFT', 'ORB'])
def test_guided_matching_keeps_a_repeated_feature_near_its_prediction_only(name, crop):
    """A texture repeated twice in the map defeats the ratio test; a prediction resolves it."""
    algorithm = create_feature_algorithm(name, max_features=800)
    frame = algorithm.detect_and_compute(crop[:, :700])
    once = algorithm.detect_and_compute(crop[:, 40:740])  # the frame's texture, shifted 40 px
    # the map holds that texture twice: as it is, and again 2000 px further right
    twice = np.concatenate([once.descriptors, once.descriptors])
    map_xy = np.concatenate([once.points_xy, once.points_xy + [2000.0, 0.0]])
    matcher = DescriptorMatcher(algorithm.norm)
    matcher.set_map(twice)
    assert len(matcher.match(frame.descriptors)) < 0.05 * len(frame.descriptors)
    # predicted 5 px off where each frame feature truly lies in the first copy
    predicted = frame.points_xy - [40.0, 0.0] + [3.0, 4.0]
    guided = matcher.match_near(frame.descriptors, predicted, map_xy, radius=20.0)
    shift = frame.points_xy[guided.frame_idx] - map_xy[guided.map_idx]
    assert len(guided) > 0.2 * len(frame.descriptors)
    assert np.mean(np.linalg.norm(shift - [40, 0], axis=1) < 2) > 0.9
    # predicted near the second copy, they match there; predicted far from both, not at all
    there = matcher.match_near(frame.descriptors, predicted + [2000.0, 0.0], map_xy, 20.0)
    assert len(there) == pytest.approx(len(guided), rel=0.1)
    assert np.all(map_xy[there.map_idx, 0] >= 2000.0 - 20.0)
    assert len(matcher.match_near(frame.descriptors, predicted + [1000.0, 0.0], map_xy,
                                  20.0)) == 0


def test_matching_before_the_map_is_set_is_a_programming_error():
    with pytest.raises(RuntimeError, match='set_map'):
        DescriptorMatcher(cv2.NORM_L2).match(np.zeros((3, 128), np.float32))


def exact_pairs(H, count=200, seed=0):
    rng = np.random.default_rng(seed)
    src = rng.uniform([0, 0], [752, 480], size=(count, 2))
    dst_h = np.column_stack([src, np.ones(count)]) @ np.asarray(H).T
    return src, dst_h[:, :2] / dst_h[:, 2:]


@pytest.mark.parametrize('method', ['RANSAC', 'MAGSAC', 'USAC_ACCURATE'])
def test_exact_homography_with_outliers_is_recovered(method):
    H = np.array([[0.8, -0.3, 220], [0.3, 0.9, -40], [2e-4, -1e-4, 1]])
    src, dst = exact_pairs(H)
    dst[:60] += np.random.default_rng(1).uniform(-200, 200, (60, 2))  # 30 % outliers
    estimate = estimate_homography(src, dst, (752, 480), (1280, 960),
                                   HomographyConfig(method=method))
    assert estimate.failure is None
    assert not estimate.inlier_mask[:60].any() and estimate.inlier_mask[60:].all()
    np.testing.assert_allclose(estimate.H, H, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize(('H', 'reason'), [
    (np.array([[1, 0, 0], [0, 1, 0], [-0.003, 0, 1.0]]), 'horizon'),
    (np.array([[0.01, 0, 100], [0, 0.01, 100], [0, 0, 1.0]]), 'area ratio'),
    (np.array([[50.0, 0, 0], [0, 50, 0], [0, 0, 1]]), 'area ratio'),
    (np.array([[60.0, 0, 0], [0, 1 / 60, 100], [0, 0, 1]]), 'ill-conditioned'),
])
def test_quality_gates_reject_implausible_homographies_with_a_reason(H, reason):
    src, dst = exact_pairs(H)
    keep = np.all(np.isfinite(dst), axis=1)
    estimate = estimate_homography(src[keep], dst[keep], (752, 480), (1280, 960),
                                   HomographyConfig(method='RANSAC', max_area_ratio=100,
                                                    min_area_ratio=1e-3))
    assert estimate.H is None and reason in estimate.failure


def test_the_condition_number_is_of_the_centred_unit_homography_whatever_its_scale():
    from feature_localizer.core.homography import _normalised_condition

    size = (200, 100)  # centred at (100, 50), its longer side 2 units: 100 px a unit
    to_unit = np.array([[0.01, 0, -1.0], [0, 0.01, -0.5], [0, 0, 1]])
    stretch = np.diag([4.0, 1.0, 1.0])  # four times as wide, in unit coordinates
    H = np.linalg.inv(to_unit) @ stretch @ to_unit
    assert _normalised_condition(H, size, size) == pytest.approx(4.0, rel=1e-12)
    assert _normalised_condition(-3.0 * H, size, size) == pytest.approx(4.0, rel=1e-12)
    assert _normalised_condition(np.eye(3), size, size) == pytest.approx(1.0, rel=1e-12)
    singular = np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0, 0.0, 1.0]])
    assert _normalised_condition(singular, size, size) > 1e12  # rounding leaves it finite


def test_too_few_matches_is_a_failure_not_an_exception():
    estimate = estimate_homography(np.zeros((5, 2)), np.zeros((5, 2)), (752, 480), (752, 480))
    assert estimate.H is None and estimate.failure == 'too few matches (5 < 12)'
    assert estimate.inliers == 0
    with pytest.raises(ValueError, match="unknown homography method 'PROSACX'"):
        HomographyConfig(method='PROSACX')


@pytest.mark.parametrize('name', ['SIFT', 'ORB', 'ORB+BEBLID', 'SIFT+FREAK', 'AKAZE', 'BRISK'])
def test_keypoints_are_where_the_features_are(name, crop):
    """Keypoints of an image and of the image turned by 180° map onto each other exactly.

    A feature at x is at W − 1 − x in the turned image. OpenCV's SIFT and ORB report positions
    off by their pyramids' resampling (SIFT by (0.25, 0.25) px, ORB by up to 0.8 px at its
    coarse levels) unless corrected; odd sizes too, where ORB's levels round.
    """
    image = np.ascontiguousarray(crop[:479, :751])
    height, width = image.shape[:2]
    algorithm = create_feature_algorithm(name)
    points = algorithm.detect_and_compute(image).points_xy
    turned = algorithm.detect_and_compute(np.ascontiguousarray(image[::-1, ::-1])).points_xy
    back = np.column_stack([width - 1 - turned[:, 0], height - 1 - turned[:, 1]])
    distance = np.linalg.norm(points[:, None, :] - back[None, :, :], axis=2)
    nearest = distance.argmin(axis=1)
    paired = distance[np.arange(len(points)), nearest] < 1.5
    assert paired.sum() > 0.7 * len(points)
    offset = (points[paired] - back[nearest[paired]]) / 2  # each image's share of the gap
    assert np.all(np.abs(np.median(offset, axis=0)) < 0.01)
    assert np.abs(offset).mean() < 0.05
