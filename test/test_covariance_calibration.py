"""The covariance's variance factors: fitted to known inflation, read with clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from feature_localizer.core.covariance_calibration import (
    CHI2_3DOF_95,
    CovarianceCalibration,
    fit_variance_factor,
    load_covariance_calibration,
    packaged_covariance_calibration,
)
from feature_localizer.errors import ConfigError


def test_errors_twice_the_variance_the_covariance_says_give_a_factor_of_two():
    rng = np.random.default_rng(1)
    covariance = np.diag([1.0, 4.0, 0.25])
    errors = rng.multivariate_normal(np.zeros(3), 2.0 * covariance, size=20000)
    raw_nees = np.einsum('ij,jk,ik->i', errors, np.linalg.inv(covariance), errors)
    factor = fit_variance_factor(raw_nees)
    assert factor == pytest.approx(2.0, rel=0.05)
    calibrated = raw_nees / factor
    assert np.mean(calibrated <= CHI2_3DOF_95) == pytest.approx(0.95, abs=0.005)


def test_the_factor_never_shrinks_a_covariance_and_needs_data():
    assert fit_variance_factor([0.1, 0.2, 0.3]) == 1.0
    with pytest.raises(ValueError, match='no localized frame'):
        fit_variance_factor([float('nan')])


def test_an_algorithm_without_its_own_factor_gets_the_most_cautious_one():
    calibration = CovarianceCalibration({'SIFT': 2.0, 'ORB': 1.2})
    assert calibration.factor('ORB') == 1.2
    assert calibration.factor('KAZE') == 2.0
    assert CovarianceCalibration().factor('SIFT') == 1.0


def test_the_packaged_calibration_was_tuned_on_a_flight_for_every_default_algorithm():
    calibration = packaged_covariance_calibration()
    assert calibration.tuned_on == 'hover_rotate'
    for name in ('SIFT', 'SURF', 'USURF', 'ORB', 'AKAZE', 'BRISK'):
        assert calibration.factor(name) >= 1.0 and calibration.frames[name] > 0


@pytest.mark.parametrize('text, key', [
    ('tuned_on: x\n', 'variance_factors'),
    ('variance_factors: [1, 2]\n', 'variance_factors'),
    ('variance_factors: {SIFT: 0.5}\n', 'variance_factors.SIFT'),
    ('variance_factors: {ORB: "big"}\n', 'variance_factors.ORB'),
    ('variance_factors: {ORB: 2}\nframes: 3\n', 'frames'),
])
def test_a_broken_calibration_file_names_the_file_and_the_key(tmp_path, text, key):
    path = tmp_path / 'calibration.yaml'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(ConfigError) as raised:
        load_covariance_calibration(path)
    assert str(path) in str(raised.value) and key in str(raised.value)
