"""The covariance calibration: fitted to known inflation, read with clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from feature_localizer.core.covariance_calibration import (
    AlgorithmCalibration,
    CHI2_3DOF_95,
    CovarianceCalibration,
    fit_calibration,
    load_covariance_calibration,
    NEAR_SCALE,
    packaged_covariance_calibration,
)
from feature_localizer.errors import ConfigError
from feature_localizer.evaluation.covariance_tuning import write_calibration


def raw_nees(rng, variance_scale):
    """NEES against a unit covariance of errors whose true variance is ``variance_scale``."""
    errors = rng.normal(size=(len(variance_scale), 3)) * np.sqrt(variance_scale)[:, None]
    return np.sum(errors ** 2, axis=1)


def test_errors_twice_as_large_as_said_and_growing_with_the_scale_change_are_fitted():
    rng = np.random.default_rng(1)
    scales = np.concatenate([rng.uniform(0.5, 1.2, 20000), rng.uniform(1.5, 4.0, 20000)])
    truth = AlgorithmCalibration(2.0, 1.5)
    nees = raw_nees(rng, np.array([truth.factor(s) for s in scales]))
    fit = fit_calibration(nees, scales)
    assert fit.variance_factor == pytest.approx(2.0, rel=0.05)
    assert fit.scale_exponent == pytest.approx(1.5, abs=0.1)
    assert (fit.frames, fit.far_frames) == (20000, 20000)
    calibrated = nees / np.array([fit.factor(s) for s in scales])
    assert np.mean(calibrated <= CHI2_3DOF_95) == pytest.approx(0.95, abs=0.005)


def test_a_covariance_too_large_is_shrunk_and_one_right_at_every_scale_gets_no_exponent():
    rng = np.random.default_rng(2)
    scales = np.concatenate([np.ones(20000), np.full(20000, 3.0)])
    fit = fit_calibration(raw_nees(rng, np.full(40000, 0.5)), scales)
    assert fit.variance_factor == pytest.approx(0.5, rel=0.05)
    assert fit.scale_exponent < 0.05  # the far frames are as well described as the near ones
    with pytest.raises(ValueError, match=f'up to {NEAR_SCALE:g}'):
        fit_calibration([3.0, 4.0], [2.0, 3.0])


def test_the_factor_grows_with_a_coarser_frame_only():
    fit = AlgorithmCalibration(2.0, 1.0)
    assert fit.factor(0.5) == fit.factor(1.0) == 2.0 and fit.factor(3.0) == 6.0


def test_an_algorithm_without_its_own_fit_gets_the_most_cautious_one():
    calibration = CovarianceCalibration({'SIFT': AlgorithmCalibration(2.0, 0.5),
                                         'ORB': AlgorithmCalibration(1.2, 1.0)})
    assert calibration.of('ORB') == calibration.algorithms['ORB']
    assert (calibration.of('KAZE').variance_factor, calibration.of('KAZE').scale_exponent) == (
        2.0, 1.0)
    assert CovarianceCalibration().of('SIFT').factor(4.0) == 1.0


def test_flight_mode_has_fits_of_its_own_else_frame_modes(tmp_path):
    frame = {'SIFT': AlgorithmCalibration(2.0, 0.5)}
    flight = {'SIFT': AlgorithmCalibration(9.0, 0.0), 'ORB': AlgorithmCalibration(3.0, 0.2)}
    calibration = CovarianceCalibration(frame, ('a',), flight, ('b', 'c'))
    assert calibration.of('SIFT', 'flight') == flight['SIFT']
    assert calibration.of('SIFT') == frame['SIFT']
    assert calibration.of('AKAZE', 'flight').variance_factor == 9.0  # flight's most cautious
    assert CovarianceCalibration(frame).of('SIFT', 'flight') == frame['SIFT']
    path = tmp_path / 'calibration.yaml'
    write_calibration(path, calibration, 'by hand')
    assert load_covariance_calibration(path) == calibration


def test_the_packaged_calibration_was_tuned_on_flights_for_every_default_algorithm():
    calibration = packaged_covariance_calibration()
    assert calibration.tuned_on == ('hover_rotate', 'z_sweep')
    assert calibration.flight_tuned_on == ('hover_rotate', 'z_sweep', 'envelope')
    for name in ('SIFT', 'SURF', 'USURF', 'ORB', 'AKAZE', 'BRISK'):
        for fit in (calibration.algorithms[name], calibration.flight_algorithms[name]):
            assert fit.variance_factor > 0.0 and fit.scale_exponent >= 0.0 and fit.frames > 100


@pytest.mark.parametrize('text, key', [
    ('tuned_on: [x]\n', 'algorithms'),
    ('algorithms: [1, 2]\n', 'algorithms'),
    ('algorithms: {SIFT: 2}\n', 'algorithms.SIFT'),
    ('algorithms: {SIFT: {variance_factor: 0.0}}\n', 'algorithms.SIFT.variance_factor'),
    ('algorithms: {ORB: {variance_factor: big}}\n', 'algorithms.ORB.variance_factor'),
    ('algorithms: {ORB: {variance_factor: 1, scale_exponent: -1}}\n',
     'algorithms.ORB.scale_exponent'),
    ('tuned_on: 3\nalgorithms: {}\n', 'tuned_on'),
    ('algorithms: {}\nflight_algorithms: {ORB: {variance_factor: -2}}\n',
     'flight_algorithms.ORB.variance_factor'),
])
def test_a_broken_calibration_file_names_the_file_and_the_key(tmp_path, text, key):
    path = tmp_path / 'calibration.yaml'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(ConfigError) as raised:
        load_covariance_calibration(path)
    assert str(path) in str(raised.value) and f"'{key}'" in str(raised.value)


def test_the_scale_change_is_the_frame_gsd_over_the_map_gsd():
    from feature_localizer.core.camera_model import CameraModel
    from feature_localizer.core.map_view import MapView
    from feature_localizer.core.prior import nadir_camera_pose

    K = np.array([[400.0, 0.0, 319.5], [0.0, 400.0, 239.5], [0.0, 0.0, 1.0]])
    camera = CameraModel(width=640, height=480, K=K)
    view = MapView(np.zeros((480, 640), np.uint8), camera, nadir_camera_pose(0.0, 0.0, 0.6))
    assert view.scale_change(nadir_camera_pose(1.0, 2.0, 1.8, 30.0), K) == pytest.approx(3.0)
    assert view.scale_change(nadir_camera_pose(0.0, 0.0, 0.6), K / 2) == pytest.approx(2.0)
