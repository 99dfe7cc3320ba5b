"""The integrity checks on known geometry: spread, rival placements, protection level, order."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from feature_localizer.core.homography import HomographyConfig
from feature_localizer.core.integrity import (
    anisotropy,
    blur_ratio,
    check_pose,
    halved,
    inlier_spread,
    inlier_view_deg,
    IntegrityConfig,
    PoseEvidence,
    protection_level,
    Rival,
    rival_placement,
)

FRAME = (640, 480)


def test_spread_is_the_hull_over_the_part_of_the_frame_that_sees_the_map():
    # the map (640×480) is the frame shifted right by 320 px: the frame sees the map in its
    # right half (x from 320 to 639), 320×480 px
    H = np.array([[1.0, 0.0, -320.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    square = np.array([[400.0, 100.0], [480.0, 100.0], [480.0, 260.0], [400.0, 260.0]])
    seen = 319.0 * 479.0  # corners are pixel centres: 0 … width − 1
    assert inlier_spread(square, H, FRAME, FRAME) == pytest.approx(80 * 160 / seen, rel=1e-6)
    assert inlier_spread(square[:2], H, FRAME, FRAME) == 0.0  # no area from two points


def test_a_second_placement_one_period_away_is_found_and_random_outliers_give_none():
    rng = np.random.default_rng(3)
    frame = rng.uniform([0, 0], FRAME, (120, 2))
    shift = np.array([200.0, 0.0])
    # 60 matches at the chosen place (identity), 60 at a copy 200 px away
    map_xy = np.concatenate([frame[:60], frame[60:] + shift])
    chosen = np.zeros(120, bool)
    chosen[:60] = True
    config = HomographyConfig()
    rival = rival_placement(frame, map_xy, chosen, np.eye(3), FRAME, FRAME, config)
    assert rival is not None and rival.inliers >= 55
    assert rival.shift == pytest.approx(200.0 / np.sqrt(639 * 479), rel=1e-3)
    scattered = np.concatenate([frame[:60], rng.uniform([0, 0], FRAME, (60, 2))])
    random_rival = rival_placement(frame, scattered, chosen, np.eye(3), FRAME, FRAME, config)
    assert random_rival is None or random_rival.inliers < 12
    # 60 frame features all matched to one map feature: a fit collapses them to a point, which
    # is no placement (such hubs are common on weakly textured maps)
    hub = np.concatenate([frame[:60], np.tile([[321.0, 123.0]], (60, 1))])
    assert rival_placement(frame, hub, chosen, np.eye(3), FRAME, FRAME, config) is None


def test_a_frame_smeared_along_one_direction_is_told_from_the_map_and_a_grainy_ground_is_not():
    import cv2

    rng = np.random.default_rng(5)
    ground = cv2.GaussianBlur(rng.uniform(0, 255, (480, 640)).astype(np.float32), (0, 0), 2.0)
    ground = np.clip(ground * 3 - 255, 0, 255).astype(np.uint8)
    smear = np.zeros((21, 21), np.float32)
    smear[10, :] = 1 / 21
    smeared = cv2.filter2D(ground, -1, smear)
    assert blur_ratio(ground, halved(ground), np.eye(3)) == pytest.approx(1.0, abs=0.05)
    assert blur_ratio(smeared, halved(ground), np.eye(3)) > 3.0
    # a ground with a grain of its own (rows): as directional in the map as in the frame
    rows = cv2.filter2D(ground, -1, smear)
    assert blur_ratio(rows, halved(rows), np.eye(3)) == pytest.approx(1.0, abs=0.05)
    # the map seen turned by 30° and at 1.3× (a rows ground turned with it): the ratio is the
    # frame's blur, not the warp's
    turn = np.vstack([cv2.getRotationMatrix2D((320, 240), 30, 1.3), [0, 0, 1]])
    frame_to_map = np.linalg.inv(turn)
    seen_ground = cv2.warpPerspective(ground, turn, (640, 480), flags=cv2.INTER_LINEAR)
    seen_rows = cv2.warpPerspective(rows, turn, (640, 480), flags=cv2.INTER_LINEAR)
    assert blur_ratio(seen_ground, halved(ground), frame_to_map) == pytest.approx(1.0, abs=0.1)
    assert blur_ratio(seen_rows, halved(rows), frame_to_map) == pytest.approx(1.0, abs=0.1)
    assert blur_ratio(cv2.filter2D(seen_ground, -1, smear), halved(ground), frame_to_map) > 3.0


def test_anisotropy_is_the_structure_tensors_eigenvalue_ratio_over_the_mask():
    """Against the tensor summed in float64 from float64 Sobel gradients of the pixels."""
    rng = np.random.default_rng(3)
    image = cv2.GaussianBlur(rng.uniform(0, 255, (120, 160)).astype(np.uint8), (0, 0), 1.5)
    image = cv2.filter2D(image, -1, np.full((1, 5), 0.2))  # smeared along x: anisotropic
    gx = cv2.Sobel(image.astype(np.float64), cv2.CV_64F, 1, 0, ksize=3)
    gy = cv2.Sobel(image.astype(np.float64), cv2.CV_64F, 0, 1, ksize=3)

    def expected(inside):
        x, y = gx[inside], gy[inside]
        low, high = np.linalg.eigvalsh([[x @ x, x @ y], [x @ y, y @ y]])
        return high / low

    part = np.zeros(image.shape, np.uint8)
    part[10:80, 20:150] = 255
    every = np.full(image.shape, 255, np.uint8)
    assert anisotropy(image) == pytest.approx(expected(every > 0), rel=1e-12)
    assert anisotropy(image, every) == pytest.approx(anisotropy(image), rel=1e-12)
    assert anisotropy(image, part) == pytest.approx(expected(part > 0), rel=1e-12)
    assert anisotropy(image, part) != pytest.approx(anisotropy(image), rel=1e-3)
    assert anisotropy(image) > 1.5  # the smear shows


def test_the_pixels_that_see_the_map_are_those_whose_centres_land_on_it():
    """The filled polygon against each pixel's centre through H; the outline when all see it."""
    from feature_localizer.core.footprint import frame_corners
    from feature_localizer.core.integrity import _filled, _seen_polygon

    rng = np.random.default_rng(8)
    width, height, map_w, map_h = 376, 240, 900, 700
    xs, ys = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    kinds = set()
    inside = np.array([[1.0, 0.0, 200.0], [0.0, 1.0, 150.0], [0.0, 0.0, 1.0]])
    for k in range(201):
        # a frame turned, scaled and shifted on the map, some seeing its edge or the horizon;
        # the last well inside it
        angle, scale = rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 2.0)
        H = np.array([[scale * np.cos(angle), -scale * np.sin(angle), rng.uniform(-400, 900)],
                      [scale * np.sin(angle), scale * np.cos(angle), rng.uniform(-400, 700)],
                      [rng.uniform(-2e-3, 2e-3), rng.uniform(-2e-3, 2e-3), 1.0]])
        H = inside if k == 200 else H
        w = H[2, 0] * xs + H[2, 1] * ys + H[2, 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            mx = (H[0, 0] * xs + H[0, 1] * ys + H[0, 2]) / w
            my = (H[1, 0] * xs + H[1, 1] * ys + H[1, 2]) / w
            truth = ((w > 0) & (mx >= -0.5) & (mx <= map_w - 0.5) & (my >= -0.5)
                     & (my <= map_h - 0.5))
        polygon = _seen_polygon(H, map_w, map_h, width, height)
        seen = _filled(polygon, width, height) == 255
        assert seen.shape == truth.shape
        # the blur check's shortcut: the outline itself exactly when every pixel sees the map
        assert np.array_equal(polygon, frame_corners(width, height)) == truth.all()
        kinds.add((bool(truth.all()), bool(truth.any()), bool((w <= 0).any())))
        # they differ only along the outline (the rasterizer's rounding): within two pixels
        band = np.ones((5, 5), np.uint8)
        inner = cv2.erode(truth.astype(np.uint8), band).astype(bool)
        outer = cv2.dilate(truth.astype(np.uint8), band).astype(bool)
        assert seen[inner].all() and not seen[~outer].any()
    assert (False, True, True) in kinds and (False, True, False) in kinds  # both were met
    assert (True, True, False) in kinds


def test_protection_level_is_k_sigma_along_the_worst_direction():
    R = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    covariance = R @ np.diag([0.01, 0.04, 0.09]) @ R.T
    assert protection_level(covariance, 2.0) == pytest.approx(2 * 0.3)


def evidence(**changes):
    good = {'height_m': 1.0, 'covariance': np.eye(6) * 1e-6, 'spread': 0.8, 'inliers': 100,
            'matches': 150, 'rival': None}
    return PoseEvidence(**(good | changes))


@pytest.mark.parametrize('changes, check, words', [
    ({'covariance': np.full((6, 6), np.nan)}, 'covariance', 'positive definite'),
    ({'covariance': -np.eye(6)}, 'covariance', 'positive definite'),
    ({'inliers': 19, 'matches': 19}, 'support', '19 inliers of 19 matches'),
    ({'inliers': 40, 'matches': 400}, 'support', '40 inliers of 400 matches'),
    ({'spread': 0.1}, 'spread', '10 %'),
    ({'view_deg': 10.5}, 'spread', '10.5° of view'),
    ({'blur': 3.5}, 'blur', '3.5× as directional'),
    ({'rival': Rival(60, 0.4)}, 'uniqueness', '60 inliers against 100'),
    ({'covariance': np.eye(6) * 0.03 ** 2}, 'uncertainty', 'protection level 0.072 m'),
])
def test_each_check_rejects_with_its_name_and_a_reason(changes, check, words):
    failure = check_pose(evidence(**changes), IntegrityConfig(), min_inliers=12)
    assert failure is not None and failure.check == check and words in failure.reason


def test_the_view_inliers_span_is_the_side_of_their_hull_in_radians_of_focal_length():
    K = np.array([[500.0, 0.0, 376.0], [0.0, 400.0, 240.0], [0.0, 0.0, 1.0]])
    rng = np.random.default_rng(2)
    inside = rng.uniform([100, 100], [200, 180], size=(200, 2))  # within a 100 × 80 px box
    corners = np.array([[100.0, 100.0], [200.0, 100.0], [200.0, 180.0], [100.0, 180.0]])
    square_rad = np.sqrt(100 * 80 / (500.0 * 400.0))
    assert inlier_view_deg(np.vstack([corners, inside]), K) == pytest.approx(
        np.degrees(square_rad))
    assert inlier_view_deg(inside, K) < np.degrees(square_rad)  # their hull is smaller
    assert inlier_view_deg(corners[:2], K) == 0.0


def test_what_passes_and_what_switching_off_lets_through():
    config = IntegrityConfig()
    assert check_pose(evidence(), config, 12) is None
    assert check_pose(evidence(rival=Rival(40, 0.4)), config, 12) is None  # < 50 % support
    assert check_pose(evidence(rival=Rival(90, 0.02)), config, 12) is None  # same place
    assert check_pose(evidence(covariance=np.eye(6) * 0.02 ** 2), config, 12) is None  # 4 cm
    off = IntegrityConfig(enabled=False)
    assert check_pose(evidence(spread=0.0, rival=Rival(99, 1.0)), off, 12) is None


@pytest.mark.parametrize('field, value', [('min_inliers', 3), ('min_inlier_share', 1.5),
                                          ('min_spread', 1.5), ('min_view_deg', 180.0),
                                          ('max_blur_ratio', 0.5),
                                          ('rival_share', 0.0),
                                          ('rival_shift', -1.0), ('protection_sigmas', 0.0),
                                          ('alert_limit', 0.0)])
def test_thresholds_outside_their_ranges_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        IntegrityConfig(**{field: value})
