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
    sight_vector,
)
from feature_localizer.errors import ConfigError
from feature_localizer.evaluation.covariance_tuning import write_calibration


def flights(rng, truth, scales):
    """Frames whose errors follow ``truth`` (`AlgorithmCalibration`) about a known raw covariance.

    Cameras 10–100 m high, tilted up to 17° about x, raw covariances diagonal and unequal.
    Returns errors, raw covariances, lines of sight and scale changes.
    """
    count = len(scales)
    height, tilt = rng.uniform(10.0, 100.0, count), rng.uniform(0.0, 0.3, count)
    sights = np.stack([np.zeros(count), np.sin(tilt) * height / np.cos(tilt), height], axis=1)
    raw = np.einsum('ni,ij->nij', rng.uniform(0.5, 2.0, (count, 3)) * 1e-2, np.eye(3))
    true = (np.array([truth.factor(s) for s in scales])[:, None, None] * raw
            + truth.scale_floor ** 2 * np.einsum('ni,nj->nij', sights, sights))
    errors = np.einsum('nij,nj->ni', np.linalg.cholesky(true), rng.normal(size=(count, 3)))
    return errors, raw, sights, scales


def nees(errors, covariances):
    return np.einsum('ni,ni->n', errors, np.linalg.solve(covariances, errors[..., None])[..., 0])


def test_errors_twice_as_large_as_said_growing_with_the_scale_change_and_a_floor_are_fitted():
    rng = np.random.default_rng(1)
    # near frames no coarser than the map (where f₀ alone holds), far ones 1.5–4× coarser
    scales = np.concatenate([rng.uniform(0.5, 1.0, 20000), rng.uniform(1.5, 4.0, 20000)])
    truth = AlgorithmCalibration(2.0, 1.5, scale_floor=0.003)
    errors, raw, sights, _ = flights(rng, truth, scales)
    fit = fit_calibration(errors, raw, sights, scales)
    assert fit.variance_factor == pytest.approx(2.0, rel=0.05)
    assert fit.scale_exponent == pytest.approx(1.5, abs=0.1)
    assert fit.scale_floor == pytest.approx(0.003, rel=0.15)
    assert (fit.frames, fit.far_frames) == (20000, 20000)
    calibrated = (np.array([fit.factor(s) for s in scales])[:, None, None] * raw
                  + fit.scale_floor ** 2 * np.einsum('ni,nj->nij', sights, sights))
    assert np.mean(nees(errors, calibrated) <= CHI2_3DOF_95) == pytest.approx(0.95, abs=0.005)


def test_a_covariance_too_large_is_shrunk_and_one_right_at_every_scale_gets_no_exponent():
    rng = np.random.default_rng(2)
    scales = np.concatenate([np.ones(20000), np.full(20000, 3.0)])
    fit = fit_calibration(*flights(rng, AlgorithmCalibration(0.5), scales))
    assert fit.variance_factor == pytest.approx(0.5, rel=0.05)
    assert fit.scale_exponent < 0.05  # the far frames are as well described as the near ones
    assert fit.scale_floor < 2e-4  # and no error along the line of sight is left over
    with pytest.raises(ValueError, match=f'up to {NEAR_SCALE:g}'):
        fit_calibration(np.ones((2, 3)), np.tile(np.eye(3), (2, 1, 1)), np.ones((2, 3)),
                        [2.0, 3.0])


def test_the_floor_moves_the_camera_along_its_line_of_sight_only():
    from feature_localizer.core.pose_refinement import PoseCovariance
    from feature_localizer.core.prior import nadir_camera_pose

    raw = PoseCovariance(np.eye(6) * 1e-4, 0.5, 100)
    fit = AlgorithmCalibration(2.0, 1.0, scale_floor=0.01)
    nadir = nadir_camera_pose(3.0, 4.0, 50.0, 30.0)
    np.testing.assert_allclose(sight_vector(nadir), [0.0, 0.0, 50.0], atol=1e-9)
    calibrated = fit.calibrated(raw, nadir, 3.0).covariance
    expected = np.eye(6) * 6e-4
    expected[2, 2] += 0.5 ** 2  # 1 % of the 50 m line of sight, vertical
    np.testing.assert_allclose(calibrated, expected, atol=1e-12)
    # tilted 30° about the camera's x axis: the line of sight is 50 / cos 30° long, along it
    from feature_localizer.core.rigid_transform import RigidTransform
    c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
    tilted = RigidTransform(nadir.R @ np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]]), nadir.t)
    sight = sight_vector(tilted)
    assert np.linalg.norm(sight) == pytest.approx(50.0 / np.cos(np.radians(30.0)))
    np.testing.assert_allclose(sight / np.linalg.norm(sight), -tilted.R[:, 2], atol=1e-12)
    assert AlgorithmCalibration(2.0).calibrated(raw, tilted, 3.0).covariance == pytest.approx(
        raw.covariance * 2.0)


def test_the_factor_grows_with_a_coarser_frame_only():
    fit = AlgorithmCalibration(2.0, 1.0)
    assert fit.factor(0.5) == fit.factor(1.0) == 2.0 and fit.factor(3.0) == 6.0


def test_an_algorithm_without_its_own_fit_gets_the_most_cautious_one():
    calibration = CovarianceCalibration({'SIFT': AlgorithmCalibration(2.0, 0.5),
                                         'ORB': AlgorithmCalibration(1.2, 1.0)})
    assert calibration.of('ORB') == calibration.algorithms['ORB']
    assert (calibration.of('KAZE').variance_factor, calibration.of('KAZE').scale_exponent) == (
        2.0, 1.0)
    floored = CovarianceCalibration({'SIFT': AlgorithmCalibration(2.0, scale_floor=0.002),
                                     'ORB': AlgorithmCalibration(1.2, scale_floor=0.001)})
    assert floored.of('KAZE').scale_floor == 0.002
    assert CovarianceCalibration().of('SIFT').factor(4.0) == 1.0


def test_flight_mode_has_fits_of_its_own_else_frame_modes(tmp_path):
    frame = {'SIFT': AlgorithmCalibration(2.0, 0.5)}
    flight = {'SIFT': AlgorithmCalibration(9.0, 0.0),
              'ORB': AlgorithmCalibration(3.0, 0.2, scale_floor=0.0012)}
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
    ('algorithms: {ORB: {variance_factor: 1, scale_floor: 0.5}}\n', 'algorithms.ORB.scale_floor'),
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
