"""SIFT on the real Oxford graffiti pair recovers the published ground-truth homography."""

import cv2
import numpy as np

from feature_localizer.core.features import create_feature_algorithm
from feature_localizer.core.footprint import apply_homography, frame_corners
from feature_localizer.core.homography import estimate_homography
from feature_localizer.core.matching import DescriptorMatcher
from feature_localizer.sample_data import sample_path


def test_sift_homography_of_graf1_to_graf3_is_within_5_px_of_the_ground_truth():
    image1 = cv2.imread(str(sample_path('graf1.png')), cv2.IMREAD_GRAYSCALE)
    image3 = cv2.imread(str(sample_path('graf3.png')), cv2.IMREAD_GRAYSCALE)
    storage = cv2.FileStorage(str(sample_path('H1to3p.xml')), cv2.FILE_STORAGE_READ)
    H_true = storage.getNode('H13').mat()
    storage.release()
    sift = create_feature_algorithm('SIFT', max_features=0)
    f1, f3 = sift.detect_and_compute(image1), sift.detect_and_compute(image3)
    matcher = DescriptorMatcher(sift.norm)
    matcher.set_map(f3.descriptors)
    matches = matcher.match(f1.descriptors)
    size1 = (image1.shape[1], image1.shape[0])
    size3 = (image3.shape[1], image3.shape[0])
    estimate = estimate_homography(f1.points_xy[matches.frame_idx],
                                   f3.points_xy[matches.map_idx], size1, size3)
    assert estimate.failure is None and estimate.inliers >= 100
    corners = frame_corners(*size1)
    error = np.linalg.norm(apply_homography(estimate.H, corners)
                           - apply_homography(H_true, corners), axis=1)
    assert error.mean() <= 5.0, error
