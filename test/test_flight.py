"""Flight mode's core: the map index, priors, the flight localizer, sensor hints.

Views are rendered from the NEON orthophoto with exact poses (`experiments.Scene.wide`: the
whole photo as the map), so every pose is checked against known ground truth.
"""

from __future__ import annotations

from dataclasses import replace
import math

import cv2
import numpy as np
import pytest

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.flight import (
    FLIGHT_COUNTERS,
    FlightConfig,
    FlightCounts,
    FlightLocalizer,
    Hints,
)
from feature_localizer.core.ground_truth import heading_deg, pose_error, wrap_deg
from feature_localizer.core.localizer import Localizer
from feature_localizer.core.map_index import level_scale_matrix, MapIndex
from feature_localizer.core.pose_fusion import CHI2_6DOF_999, fused_pose
from feature_localizer.core.prior import (
    given_prior,
    innovation,
    MotionModel,
    nadir_camera_pose,
    Prior,
    PriorError,
    rotation_about_z,
    TrackPredictor,
)
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.core.sensor_priors import camera_height, SensorBuffer
from feature_localizer.core.tracking import TrackingConfig
from feature_localizer.evaluation.criteria import is_correct, is_false_fix
from feature_localizer.evaluation.experiments import PriorOffset, sample_image, Scene
from feature_localizer.sim.trajectories import attitude


@pytest.fixture(scope='module')
def scene() -> Scene:
    """The wide scene: the whole orthophoto as a 2299 × 2472 map, one pixel per texel."""
    return Scene.wide(sample_image('yellowstone_forest.png'))


@pytest.fixture(scope='module')
def orb_flight(scene: Scene, tmp_path_factory: pytest.TempPathFactory) -> FlightLocalizer:
    """ORB (fast) flight mode over the wide scene, its index cached in a test folder."""
    cache = tmp_path_factory.mktemp('map_index')
    return FlightLocalizer(Localizer(scene.map_view, scene.camera, 'ORB'), cache_dir=cache)


def test_level_pixels_are_area_centres():
    """Level pixel (0, 0) of a 2× level is the centre of map pixels 0 and 1: (0.5, 0.5)."""
    centre = level_scale_matrix(2.0) @ np.array([0.5, 0.5, 1.0])
    assert centre[:2] == pytest.approx([0.0, 0.0])
    image = np.zeros((8, 8), np.uint8)
    image[2:4, 4:6] = 255  # one bright 2×2 block: level pixel (2, 1)
    level = cv2.resize(image, (4, 4), interpolation=cv2.INTER_AREA)
    bright = np.argwhere(level == 255)
    assert bright.tolist() == [[1, 2]]
    assert (level_scale_matrix(2.0) @ [4.5, 2.5, 1.0])[:2] == pytest.approx([2.0, 1.0])


def test_map_index_lookup_finds_exactly_the_features_in_a_rectangle(tmp_path):
    image = sample_image('yellowstone_forest.png')[:1500, :2100]  # three tiles wide
    index = MapIndex.build(image, 'ORB', cache_dir=tmp_path)
    level = index.levels[0]
    xy = level.points_xy
    assert xy[:, 0].max() > 1100  # features beyond the first tile
    for x0, y0, x1, y1 in ((0, 0, 100, 100), (1000, 200, 1100, 900), (1900, 1400, 2500, 2000)):
        expected = np.flatnonzero((xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0)
                                  & (xy[:, 1] <= y1))
        assert sorted(level.features_in(x0, y0, x1, y1)) == expected.tolist()
    rounded = {(round(x, 2), round(y, 2)) for x, y in xy}
    assert len(rounded) > 0.97 * len(xy)  # overlapping tiles keep each keypoint once


def test_map_index_is_cached_by_content_and_parameters(tmp_path):
    image = sample_image('yellowstone_forest.png')[:600, :700]
    first = MapIndex.build(image, 'ORB', cache_dir=tmp_path)
    again = MapIndex.build(image, 'ORB', cache_dir=tmp_path)
    assert not first.report.from_cache and again.report.from_cache
    for a, b in zip(first.levels, again.levels, strict=True):
        assert np.array_equal(a.features.descriptors, b.features.descriptors)
        assert np.allclose(a.points_xy, b.points_xy)
    other = MapIndex.build(image, 'ORB', {'fast_threshold': 30}, cache_dir=tmp_path)
    assert not other.report.from_cache
    changed = image.copy()
    changed[0, 0] ^= 1
    assert not MapIndex.build(changed, 'ORB', cache_dir=tmp_path).report.from_cache
    (tmp_path / 'x').write_text('')
    for cached in tmp_path.glob('*.npz'):
        cached.write_bytes(b'broken')  # a damaged cache is detected again, not trusted
    assert not MapIndex.build(image, 'ORB', cache_dir=tmp_path).report.from_cache


def test_track_predicts_constant_velocity_exactly():
    track = TrackPredictor()
    covariance = np.diag([1e-6] * 3 + [1e-6] * 3)
    for k in range(2):
        T = RigidTransform.from_rotation_translation(
            attitude(0, 0, math.radians(10 * k)) @ np.diag([1.0, -1.0, -1.0]),
            [0.1 * k, -0.05 * k, 1.0 + 0.02 * k])
        track.update(0.1 * k, T, covariance)
    prior = track.predict(0.3)
    assert prior is not None
    assert prior.T_world_cam.t == pytest.approx([0.3, -0.15, 1.06])
    assert prior.yaw_deg == pytest.approx(30.0)
    assert prior.sigma_xy_m >= 0.01 * 1.06  # the floor
    assert track.predict(5.0) is None  # too old to predict from


def test_track_turns_on_about_every_axis_and_is_surer_of_a_tilt_it_saw_turning():
    """A roll rate is predicted on (not held), and its σ grows with the unmodelled rate only."""
    model = MotionModel()
    track = TrackPredictor(model)
    covariance = np.diag([1e-6] * 3 + [1e-8] * 3)
    roll_rate, pitch_rate, yaw_rate = 20.0, -10.0, 30.0  # deg/s
    for k in range(2):
        t = k / 30
        T = RigidTransform.from_rotation_translation(
            cv2.Rodrigues(np.radians([roll_rate, pitch_rate, yaw_rate]) * t)[0]
            @ np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 1.0])
        track.update(t, T, covariance)
    prior = track.predict(3 / 30)
    assert prior is not None
    expected = (cv2.Rodrigues(np.radians([roll_rate, pitch_rate, yaw_rate]) * 3 / 30)[0]
                @ np.diag([1.0, -1.0, -1.0]))
    assert np.allclose(prior.T_world_cam.R, expected, atol=1e-9)
    assert prior.sigma_tilt_deg == pytest.approx(model.floor_tilt_deg)  # sure of the rate
    later = track.predict(1 / 30 + 0.3)  # the tilt turns on for tilt_turn_horizon_s only
    assert later is not None
    horizon = model.tilt_turn_horizon_s
    assert np.allclose(later.T_world_cam.R, cv2.Rodrigues(np.radians(
        [roll_rate * horizon, pitch_rate * horizon, yaw_rate * 0.3]))[0]
        @ cv2.Rodrigues(np.radians([roll_rate, pitch_rate, yaw_rate]) / 30)[0]
        @ np.diag([1.0, -1.0, -1.0]), atol=1e-9)
    one_fix = TrackPredictor(model)
    one_fix.update(0.0, RigidTransform.from_rotation_translation(expected, [0.0, 0.0, 1.0]),
                   covariance)
    held = one_fix.predict(2 / 30)  # no rate known: the tilt may have turned at any
    assert held is not None and np.allclose(held.T_world_cam.R, expected)
    assert held.sigma_tilt_deg == pytest.approx(model.floor_tilt_deg
                                                + model.tilt_rate_sigma_deg_s * 2 / 30)


def _shaken_fixes(track: TrackPredictor, count: int, jitter_m: float, jitter_deg: float,
                  rng: np.random.Generator, start: int = 0) -> list[tuple[float, float]]:
    """Feed a track the fixes of a shaking camera; how far each landed from its prediction.

    ``count`` fixes of a 30 Hz camera flying east at 0.3 m/s and turning at 10°/s, each shaken
    by white noise of ``jitter_m`` per axis and ``jitter_deg`` of yaw. Returned for each
    predicted fix: its larger offset in x or y, in σ of the prediction, and its yaw's, in σ.
    """
    covariance = np.diag([1e-6] * 3 + [1e-8] * 3)
    misses = []
    for k in range(start, start + count):
        t = k / 30
        shake = rng.normal(0.0, 1.0, 3)
        T = nadir_camera_pose(0.3 * t + jitter_m * shake[0], jitter_m * shake[1], 1.0,
                              10.0 * t + jitter_deg * shake[2])
        prior = track.predict(t)
        if prior is not None and track.knows_velocity:
            offset = T.t[:2] - prior.T_world_cam.t[:2]
            misses.append((float(np.max(np.abs(offset))) / prior.sigma_xy_m,
                           abs(wrap_deg(heading_deg(T) - prior.yaw_deg)) / prior.sigma_yaw_deg))
        track.update(t, T, covariance)
    return misses


def test_a_shaking_camera_widens_the_prediction_and_a_smooth_one_does_not():
    """Covariance matching (`Inflation`) widens the σ to cover a jitter the model lacks.

    They stay the model's on a smooth flight, come back once the shaking stops, are capped,
    and outlive a lost track.
    """
    rng = np.random.default_rng(7)
    model = MotionModel()
    smooth = TrackPredictor(model)
    _shaken_fixes(smooth, 90, 0.0, 0.0, rng)
    assert smooth.inflation.factors == pytest.approx([1.0] * 4)
    # white jitter of 1 % of height: the constant-velocity prediction is off by √6 of it per
    # axis, 2.4 times the model's floor of 1 % of height; and 1° of yaw, its floor
    roomy = replace(model, max_inflation=8.0)
    shaking, fixed = TrackPredictor(roomy), TrackPredictor(replace(model, max_inflation=1.0))
    widened = _shaken_fixes(shaking, 300, 0.01, 1.0, np.random.default_rng(8))[30:]
    as_modelled = _shaken_fixes(fixed, 300, 0.01, 1.0, np.random.default_rng(8))[30:]
    inside = np.mean(np.array(widened) <= 3.0, axis=0)
    inside_model = np.mean(np.array(as_modelled) <= 3.0, axis=0)
    assert np.all(inside >= 0.97), inside  # 3 σ of the widened prediction hold the fixes
    assert np.all(inside_model <= 0.9), inside_model  # 3 σ of the model's do not
    assert fixed.inflation.factors == pytest.approx([1.0] * 4)
    xy, z, yaw, _ = shaking.inflation.factors
    # quick to widen, slow to narrow: it settles above the plain mean's 2.4, below its cap
    assert 2.4 < xy < roomy.max_inflation and 2.4 < yaw < roomy.max_inflation
    assert z == pytest.approx(1.0)  # no shaking in height: its σ stays the model's
    # the prediction says how much it was widened; a sensor's σ that replaces one is not
    prior = shaking.predict(shaking.last_stamp + 1 / 30)
    assert prior.widening == pytest.approx(tuple(shaking.inflation.factors))
    sensed = prior.with_attitude(prior.T_world_cam.R, 0.5).with_height(prior.height_m, 1e-4)
    assert sensed.widening == pytest.approx((xy, 1.0, yaw, 1.0))
    shaking.reset()  # a lost track: the vehicle still shakes
    assert shaking.inflation.factors[0] == pytest.approx(xy)
    _shaken_fixes(shaking, 5 * model.narrow_fixes, 0.0, 0.0, rng, start=400)
    assert shaking.inflation.factors[:3] == pytest.approx([1.0] * 3, abs=0.05)  # calm again
    violent = TrackPredictor(model)
    _shaken_fixes(violent, 60, 0.1, 5.0, rng)
    assert violent.inflation.factors[[0, 2]] == pytest.approx([model.max_inflation] * 2)
    with pytest.raises(ValueError, match='widen_fixes'):
        MotionModel(widen_fixes=0)
    with pytest.raises(ValueError, match='tilt_turn_horizon_s'):
        MotionModel(tilt_turn_horizon_s=-0.1)


def test_priors_nobody_can_use_are_refused():
    nadir = nadir_camera_pose(0, 0, 1.0)
    with pytest.raises(PriorError, match='not above the ground'):
        Prior(nadir_camera_pose(0, 0, -1.0), 0.1, 0.1, 5, 5)
    with pytest.raises(PriorError, match='positive'):
        Prior(nadir, 0.0, 0.1, 5, 5)
    with pytest.raises(PriorError, match='not finite'):
        Prior(nadir, math.nan, 0.1, 5, 5)
    sideways = RigidTransform.from_rotation_translation(attitude(math.radians(80), 0, 0)
                                                        @ nadir.R, nadir.t)
    with pytest.raises(PriorError, match='tilted'):
        Prior(sideways, 0.1, 0.1, 5, 5)


def test_innovation_is_the_mahalanobis_distance():
    prior = Prior(nadir_camera_pose(0, 0, 1.0), 0.1, 0.1, 10.0, 5.0)
    moved = nadir_camera_pose(0.2, 0, 1.0)  # 2 σ east
    assert innovation(prior, moved, np.zeros((6, 6))) == pytest.approx(4.0)
    turned = nadir_camera_pose(0, 0, 1.0, 30.0)  # 3 σ of yaw
    assert innovation(prior, turned, np.zeros((6, 6))) == pytest.approx(9.0)


def test_imu_and_range_hints_and_their_refusals():
    buffer = SensorBuffer()
    assert not buffer.add_imu(0.0, [0, 0, 0, 0])
    assert not buffer.add_imu(0.0, [math.nan, 0, 0, 1])
    assert not buffer.add_range(0.0, -1.0)
    assert not buffer.add_range(0.0, math.nan)
    assert not buffer.add_range(0.0, 50.0, 0.1, 40.0)
    assert sum(buffer.refused.values()) == 5 and buffer.hints(0.0) is None
    roll = math.radians(20)
    body = RigidTransform.from_rotation_translation(attitude(roll, 0, 0), [0, 0, 2.0])
    assert buffer.add_imu(1.0, body.quat_xyzw)
    assert buffer.add_range(1.0, 2.0 / math.cos(roll))  # along the tilted body's −z
    hints = buffer.hints(1.02)
    assert hints is not None and hints.height_m == pytest.approx(2.0)
    assert np.allclose(hints.R_world_cam, body.R)
    assert buffer.hints(1.5) is None  # nothing near enough in time
    T_body_cam = RigidTransform.from_rotation_translation(np.eye(3), [0, 0, -0.05])
    assert camera_height(1.0, np.eye(3), T_body_cam) == pytest.approx(0.95)


def test_a_bounded_sensor_buffer_forgets_old_samples_and_a_timeline_that_went_back():
    buffer = SensorBuffer(horizon_s=1.0)
    level = [0.0, 0.0, 0.0, 1.0]
    for i in range(30):  # 3 s at 10 Hz
        assert buffer.add_imu(100.0 + 0.1 * i, level)
    assert buffer.hints(100.0) is None and buffer.hints(102.0) is not None  # 2 s behind: gone
    assert buffer.add_imu(50.0, level)  # the stream restarted (a looping replay)
    assert buffer.hints(50.0) is not None and buffer.hints(102.9) is None
    unbounded = SensorBuffer()
    for i in range(30):
        unbounded.add_imu(100.0 + 0.1 * i, level)
    assert unbounded.hints(100.0) is not None


def test_a_given_pose_takes_its_uncertainty_from_a_ros_covariance():
    pose = nadir_camera_pose(1.0, 2.0, 100.0, 30.0)
    covariance = np.diag([4.0, 9.0, 1.0, 0.0, math.radians(5) ** 2, math.radians(20) ** 2])
    prior = given_prior(pose, covariance, 'initialpose')
    assert (prior.sigma_xy_m, prior.sigma_z_m) == pytest.approx((3.0, 1.0))
    assert (prior.sigma_yaw_deg, prior.sigma_tilt_deg) == pytest.approx((20.0, 5.0))
    assert prior.source == 'initialpose'
    # RViz's "2D Pose Estimate" states no z, roll and pitch: those take the defaults
    flat = given_prior(pose, np.diag([0.25, 0.25, 0.0, 0.0, 0.0, 0.07]))
    assert flat.sigma_z_m == pytest.approx(10.0) and flat.sigma_tilt_deg == 10.0
    assert given_prior(pose).sigma_xy_m == pytest.approx(10.0)
    with pytest.raises(PriorError, match='not above the ground'):
        given_prior(nadir_camera_pose(0, 0, 0.0))


def test_a_crowded_window_keeps_the_strongest_share_of_every_cell():
    import cv2

    from feature_localizer.core.features import Features
    from feature_localizer.core.flight import _strongest
    from feature_localizer.core.map_index import _indexed, CELL_SIDE

    rng = np.random.default_rng(2)
    keypoints = []
    for cell_x, strength in ((0, 100.0), (1, 1.0)):  # a high-contrast cell, a faint one
        for _ in range(100):
            x = cell_x * CELL_SIDE + rng.uniform(0, CELL_SIDE - 1)
            keypoints.append(cv2.KeyPoint(float(x), float(rng.uniform(0, CELL_SIDE - 1)),
                                          7.0, -1, float(strength * rng.uniform(1, 2))))
    level = _indexed(0, np.zeros((CELL_SIDE, 2 * CELL_SIDE), np.uint8),
                     Features(tuple(keypoints), np.zeros((200, 32), np.uint8)))
    rows = np.arange(200)
    kept = _strongest(level, rows, 50)
    assert len(kept) == 50 and np.sum(kept < 100) == 25  # half from each cell
    assert list(kept) == sorted(kept)
    faint = level.responses[100:]
    assert set(kept[kept >= 100]) == set(100 + np.argsort(-faint)[:25])  # each cell's best
    strong = level.responses[:100]
    assert set(kept[kept < 100]) == set(np.argsort(-strong)[:25])
    assert np.array_equal(_strongest(level, rows, 500), rows)
    # a window that cuts the faint cell: its share is of the features inside
    part = level.features_in(0, 0, 1.5 * CELL_SIDE, CELL_SIDE - 1)
    inside = [r for r in range(100, 200) if level.points_xy[r, 0] <= 1.5 * CELL_SIDE]
    limit = len(part) // 2
    kept = _strongest(level, part, limit)
    ranked = sorted(inside, key=lambda r: -level.responses[r])
    share = math.ceil(len(inside) * limit / len(part))
    assert 0 < share < len(inside)
    assert set(kept[kept >= 100]) == set(ranked[:share])


def test_the_ground_facing_part_of_a_steep_view_is_clipped_whatever_the_homographys_sign():
    from feature_localizer.core.flight import ground_facing_part, MAX_OBLIQUE_STRETCH
    from feature_localizer.core.footprint import frame_corners
    from feature_localizer.core.map_view import MapView

    corners = frame_corners(752, 480)
    K = np.array([[450.0, 0, 375.5], [0, 450.0, 239.5], [0, 0, 1]])
    map_camera = CameraModel.pinhole(1000, 1000, 500.0, 500.0, 499.5, 499.5)
    view = MapView(np.zeros((1000, 1000), np.uint8), map_camera, nadir_camera_pose(0, 0, 10.0))
    level = view.homography_from(nadir_camera_pose(0, 0, 5.0), K)
    assert ground_facing_part(corners, level) is corners  # nadir: all of it
    steep = nadir_camera_pose(0, 0, 5.0)
    steep = RigidTransform.from_rotation_translation(
        steep.R @ attitude(math.radians(50), 0, 0), steep.t)  # 50° about the image x axis
    H = view.homography_from(steep, K)
    kept = ground_facing_part(corners, H)
    assert kept is not None and len(kept) == 4 and np.ptp(kept[:, 1]) < 479
    for sign in (1.0, -1.0):  # a homography is known up to scale, sign included
        again = ground_facing_part(corners, sign * H)
        assert again is not None and np.allclose(again, kept)
    depth = np.column_stack([kept, np.ones(4)]) @ H[2]
    centre_depth = H[2] @ [375.5, 239.5, 1.0]
    assert np.all(depth / centre_depth >= MAX_OBLIQUE_STRETCH ** (-2 / 3) - 1e-9)


def _view(scene, x, y, scale, yaw):
    truth = nadir_camera_pose(x, y, scene.height_at_scale(scale), yaw)
    return truth, scene.renderer.render(truth)


@pytest.mark.parametrize('scale', [0.25, 0.5, 3.0, 5.0])
def test_a_prior_aided_view_is_correct_where_frame_mode_breaks(scene, orb_flight, scale):
    """ORB in frame mode breaks down at 2.25×; with a prior the view is normalized.

    At 0.25× the view is 188 × 120 map pixels: it and its window are matched magnified 2×.
    """
    truth, frame = _view(scene, 0.1, -0.2, scale, 70.0)
    prior = PriorOffset().prior(truth, np.random.default_rng(1))
    outcome = orb_flight.localize(frame, 0.0, prior=prior)
    assert outcome.mode == 'prior' and outcome.localized, outcome.result.failure
    error = pose_error(outcome.result.T_world_cam, truth)
    assert is_correct(error.position_rel_height, error.rotation_deg)
    assert outcome.innovation is not None and outcome.innovation < 18.5


def test_a_fix_that_disagrees_with_a_confident_prior_is_gated(scene, orb_flight):
    """Off by 5 map pixels, within the guided matching's smallest radius, but 17 σ away."""
    truth, frame = _view(scene, -0.3, 0.2, 1.0, 0.0)
    shift = 5 * scene.map_view.gsd_m
    off = RigidTransform.from_rotation_translation(truth.R, truth.t + [shift, 0.0, 0.0])
    gated_before = orb_flight.counts.gated
    outcome = orb_flight.localize(frame, 0.0, prior=Prior(off, shift / 17, 1e-4, 0.05, 0.05))
    assert outcome.result.check == 'gate' and not outcome.localized
    assert outcome.result.T_world_cam is None and 'σ from the prior' in outcome.result.failure
    assert orb_flight.counts.gated == gated_before + 1


def test_a_confident_prior_25_degrees_off_gives_no_pose(scene, orb_flight):
    """Guided matching finds nothing consistent where the prior says; nothing is reported."""
    truth, frame = _view(scene, -0.3, 0.2, 1.0, 0.0)
    wrong_yaw = RigidTransform.from_rotation_translation(rotation_about_z(25.0) @ truth.R,
                                                         truth.t)
    outcome = orb_flight.localize(frame, 0.0, prior=Prior(wrong_yaw, 0.01, 0.01, 1.0, 1.0))
    assert not outcome.localized and outcome.result.T_world_cam is None
    assert outcome.result.check in ('gate', 'homography', 'support', 'spread', 'uniqueness')


def test_an_initial_pose_off_the_map_is_refused(orb_flight):
    far = Prior(nadir_camera_pose(50.0, 50.0, 1.0), 0.05, 0.05, 5.0, 5.0, 'initial_pose')
    with pytest.raises(PriorError, match='does not see the map'):
        orb_flight.set_initial_pose(far)
    assert orb_flight.counts.refused['prior outside the map'] >= 1


def test_first_fix_from_no_prior_and_relocalization_after_a_kidnap(scene, orb_flight):
    """Global search gives the first fix; after a jump the track is lost and found again.

    Nothing in between is reported more than 5 % of the height off.
    """
    orb_flight.reset()
    height = scene.height_at_scale(1.5)
    first_fix = kidnap_fix = None
    modes = []
    for k in range(30):
        if k < 12:
            x, y, yaw = -0.9 + 0.01 * k, -0.6, 20.0 + k
        else:  # kidnapped: 1.9 m away, turned
            x, y, yaw = 0.8 + 0.01 * k, 0.7, 150.0 + k
        truth = nadir_camera_pose(x, y, height, yaw)
        outcome = orb_flight.localize(scene.renderer.render(truth), 0.05 * k,
                                      Hints(truth.R, 2.0, height, 0.02 * height))
        modes.append(outcome.mode)
        if outcome.localized:
            error = pose_error(outcome.result.T_world_cam, truth)
            assert not is_false_fix(error.position_rel_height, error.rotation_deg), k
            correct = is_correct(error.position_rel_height, error.rotation_deg)
            if correct and first_fix is None:
                first_fix = k
            if correct and k >= 12 and kidnap_fix is None:
                kidnap_fix = k
    assert modes[0] == 'global' and first_fix is not None and first_fix < 10
    assert 'lost' in modes[12:]
    assert kidnap_fix is not None and kidnap_fix < 12 + 10


def test_an_imu_that_disagrees_with_every_match_is_never_trusted_into_a_wrong_pose(
        scene, orb_flight):
    """An IMU 55° off: no wrong pose, and the track follows the views, not the IMU.

    Tracked points are warped by the track's own prediction, not by the IMU's attitude, so
    once two fixes give a velocity, the frames are tracked however wrong the IMU is. (Warped
    by the IMU's attitude, every tracked frame failed and 6 of the 16 frames were fixed.)
    """
    orb_flight.reset()
    height = scene.height_at_scale(1.5)
    modes, fixes = [], 0
    for k in range(16):
        truth = nadir_camera_pose(-0.5 + 0.01 * k, 0.3, height, 40.0 + k)
        bad_imu = attitude(math.radians(55.0), 0.0, 0.0) @ truth.R
        outcome = orb_flight.localize(scene.renderer.render(truth), 0.05 * k,
                                      Hints(bad_imu, 2.0, height, 0.02 * height))
        modes.append(outcome.mode)
        if outcome.localized:
            fixes += 1
            error = pose_error(outcome.result.T_world_cam, truth)
            assert not is_false_fix(error.position_rel_height, error.rotation_deg), k
    assert modes[0] == 'global'
    assert modes.count('track') >= 12 and fixes >= 14


def test_a_due_re_anchor_that_fails_is_tracked_on_from_the_old_anchor(scene, orb_flight):
    """Re-anchors fall due every 3 frames and fail: the frames are tracked on, none lost.

    The detections are steered by an IMU 55° off; the tracked points by the track's own
    prediction, from the anchor the failed detection was to replace.
    """
    flight = FlightLocalizer(orb_flight.localizer,
                             FlightConfig(tracking=TrackingConfig(reanchor_every=3)),
                             cache_dir='')
    height = scene.height_at_scale(1.5)
    modes = []
    for k in range(16):
        truth = nadir_camera_pose(-0.5 + 0.01 * k, 0.3, height, 40.0 + k)
        imu = truth.R if k < 3 else attitude(math.radians(55.0), 0.0, 0.0) @ truth.R
        outcome = flight.localize(scene.renderer.render(truth), 0.05 * k,
                                  Hints(imu, 2.0, height, 0.02 * height))
        modes.append(outcome.mode)
        assert outcome.localized, (k, outcome.result.failure)
        error = pose_error(outcome.result.T_world_cam, truth)
        assert is_correct(error.position_rel_height, error.rotation_deg), k
    flight.close()
    assert modes[:3] == ['global', 'prior', 'track']  # a good IMU until the track holds
    assert set(modes[3:]) == {'track'}
    assert flight.counts.reanchor_tracked >= 3  # due at 3, 6, 9, 12 frames from the anchor
    assert flight.counts.track_lost == 0


def test_every_counter_of_flight_mode_is_reported_under_a_name_of_its_own():
    """Each integer counter of `FlightCounts` is in `FLIGHT_COUNTERS` once, with its value.

    The evaluation's report and flight line and a node's ``/diagnostics`` read that table, so a
    counter left out of it would be counted and never shown.
    """
    from dataclasses import fields

    counters = [f.name for f in fields(FlightCounts) if f.type == 'int']
    assert sorted(c.field for c in FLIGHT_COUNTERS) == sorted(counters)
    for part in ('key', 'label'):
        assert len({getattr(c, part) for c in FLIGHT_COUNTERS}) == len(FLIGHT_COUNTERS)
    counts = replace(FlightCounts(), **{name: n for n, name in enumerate(counters, start=1)})
    assert counts.counters() == {c.key: counters.index(c.field) + 1 for c in FLIGHT_COUNTERS}


def test_a_motion_blurred_frame_fails_as_tracked_and_the_track_goes_on(scene, orb_flight):
    """A frame smeared along one direction in the middle of a track.

    Smeared over 15 px, its tracked pose fails the blur check; that is the frame's outcome
    (mode ``track``, not detected again: a detection of it fails the same check), the points
    are kept, and a re-anchor is due: in order, the next (sharp) frame is detected and anchors
    again, and the frames after it are tracked. Smeared over 9 px (as a shaking camera's frame
    may be), a frame passes it, tracked. Every pose given is correct.
    """
    flight = FlightLocalizer(orb_flight.localizer, cache_dir='')
    height = scene.height_at_scale(1.5)

    def smeared(frame: np.ndarray, px: int) -> np.ndarray:
        line = np.zeros((px, px), np.float32)
        line[px // 2, :] = 1 / px
        return np.asarray(cv2.filter2D(frame, -1, line, borderType=cv2.BORDER_REFLECT))

    outcomes = []
    for k in range(8):
        truth = nadir_camera_pose(-0.5 + 0.01 * k, 0.3, height, 40.0 + k)
        frame = scene.renderer.render(truth)
        if k in (2, 4):  # past the gate (`IntegrityConfig.max_blur_ratio`) at 15 px, not at 9
            frame = smeared(frame, {2: 9, 4: 15}[k])
        outcome = flight.localize(frame, 0.05 * k)
        outcomes.append(outcome)
        if outcome.localized:
            error = pose_error(outcome.result.T_world_cam, truth)
            assert is_correct(error.position_rel_height, error.rotation_deg), k
    flight.close()
    blurred = outcomes[4]
    assert blurred.mode == 'track' and not blurred.localized
    assert blurred.result.check == 'blur'
    assert flight.counts.track_failed == 1 and flight.counts.track_lost == 0
    assert [o.mode for o in outcomes] == ['global', 'prior', 'track', 'track', 'track',
                                          'prior', 'track', 'track']
    assert all(o.localized for k, o in enumerate(outcomes) if k != 4)


@pytest.mark.slow
@pytest.mark.parametrize('algorithm', ['ORB', 'BRISK'])
def test_envelope_flight_in_flight_mode_with_and_without_its_sensors(rendered_flight, algorithm):
    """The envelope's bag holds Imu and Range; flight mode fixes it, with them and without.

    The first fix comes within 10 frames, at the top of the descent where the map fills 13 % of
    the frame (ORB's and BRISK's came late before the covariance's scale floor), and no pose is
    more than 5 % of the height off.
    """
    from feature_localizer.evaluation.run import evaluate, EvaluationInputs, read_sensors
    from feature_localizer.io.dataset import load_dataset

    dataset = load_dataset(rendered_flight('envelope', 2.0))
    sensors = read_sensors(dataset)
    assert sensors.kinds == ('imu', 'range') and not sensors.refused
    inputs = EvaluationInputs.of(dataset)
    for use_sensors in (True, False):
        report = evaluate(inputs, algorithm, mode='flight', sensors=use_sensors)
        assert report.mode == 'flight' and report.false_fixes == 0
        assert report.prior_inputs == (('own fixes', 'imu', 'range') if use_sensors
                                       else ('own fixes',))
        first = next(f.index for f in report.frames if f.localized)
        assert first < 10
        assert report.correct >= 0.9 * len(report.frames)
        assert {f.mode for f in report.frames} <= {'prior', 'global', 'lost', 'track'}
        # the global search's fix is not tracked from: the next frame is detected, and anchors
        assert report.frames[first].mode == 'global'
        assert report.frames[first + 1].mode == 'prior'


def test_upright_surfs_global_search_turns_the_frame_to_find_a_first_fix(monkeypatch):
    """USURF cannot match a frame turned 100° from the map; the search's turned copies can."""
    from feature_localizer.core.features import is_rotation_invariant
    import feature_localizer.core.flight as flight_module

    assert not is_rotation_invariant('USURF') and not is_rotation_invariant('FAST+BRIEF')
    assert is_rotation_invariant('SURF') and is_rotation_invariant('FAST+FREAK')
    small = Scene.wide(sample_image('yellowstone_forest.png')[600:1400, 600:1400])
    truth = nadir_camera_pose(0.05, -0.03, small.height_at_scale(1.0), 100.0)
    frame = small.renderer.render(truth)
    hints = Hints(height_m=float(truth.t[2]), sigma_height_m=0.01 * float(truth.t[2]))

    def first_search(step_deg: float):
        monkeypatch.setattr(flight_module, 'GLOBAL_TURN_STEP_DEG', step_deg)
        flight = FlightLocalizer(Localizer(small.map_view, small.camera, 'USURF'), cache_dir='')
        return flight.localize(frame, 0.0, hints)

    unturned = first_search(360.0)  # the frame only as it is
    assert unturned.mode == 'global' and not unturned.localized
    turned = first_search(30.0)
    assert turned.mode == 'global' and turned.localized, turned.result.failure
    error = pose_error(turned.result.T_world_cam, truth)
    assert is_correct(error.position_rel_height, error.rotation_deg)


def test_magnified_features_are_placed_in_the_images_own_pixels():
    """Features of a crop magnified 2× land where the whole image's magnified ones do."""
    from feature_localizer.core.features import create_feature_algorithm
    from feature_localizer.core.flight import magnified_features

    image = sample_image('yellowstone_forest.png')[300:500, 300:560]
    algorithm = create_feature_algorithm('SIFT', max_features=0)  # every keypoint, no budget
    whole = magnified_features(algorithm, image, 2)
    part = magnified_features(algorithm, image[40:160, 60:220], 2, (60, 40))
    assert len(part) > 50
    xy, part_xy = whole.points_xy, part.points_xy
    inner = ((part_xy[:, 0] > 80) & (part_xy[:, 0] < 200) & (part_xy[:, 1] > 60)
             & (part_xy[:, 1] < 140))  # away from the crop's edges

    def twinned(points):  # share of the points with a whole-image keypoint within 0.1 px
        nearest = np.min(np.linalg.norm(points[:, None] - xy[None], axis=2), axis=1)
        return np.mean(nearest < 0.1)

    assert twinned(part_xy[inner]) > 0.6
    assert twinned(part_xy[inner] - [60, 40]) < 0.05  # and not where a wrong origin puts them
    assert np.median([kp.size for kp in part.keypoints]) < np.median(
        [kp.size for kp in algorithm.detect_and_compute(cv2.resize(image[40:160, 60:220], None,
                                                                   fx=2, fy=2)).keypoints])


def test_the_global_search_stops_at_the_first_candidate_with_enough_inliers(scene, monkeypatch,
                                                                             tmp_path):
    """Without a height hint every scale is a candidate; a strong fix ends the search early."""
    import feature_localizer.core.flight as flight_module

    truth = nadir_camera_pose(0.1, -0.05, scene.height_at_scale(1.0), 30.0)
    frame = scene.renderer.render(truth)

    def search(enough: int) -> tuple[object, list[int]]:
        monkeypatch.setattr(flight_module, 'GLOBAL_ENOUGH_INLIERS', enough)
        flight = FlightLocalizer(Localizer(scene.map_view, scene.camera, 'ORB'),
                                 cache_dir=tmp_path)
        inliers: list[int] = []
        solved = flight._solved

        def counted(*args, **kwargs):
            outcome = solved(*args, **kwargs)
            inliers.append(outcome.result.inliers if outcome.localized else 0)
            return outcome

        monkeypatch.setattr(flight, '_solved', counted)
        return flight.localize(frame, 0.0), inliers

    enough = flight_module.GLOBAL_ENOUGH_INLIERS
    everything, all_inliers = search(10**9)  # never enough: every scale is tried
    scales = len(flight_module.FlightConfig().global_scales)
    assert len(all_inliers) == scales
    early, early_inliers = search(enough)
    first_enough = next(i for i, n in enumerate(all_inliers) if n >= enough)
    # RANSAC draws differ between the runs: the counts, not each candidate's inliers, agree
    assert len(early_inliers) == first_enough + 1 < scales, (early_inliers, all_inliers)
    assert early_inliers[-1] >= enough and all(n < enough for n in early_inliers[:-1])
    for outcome in (everything, early):
        assert outcome.mode == 'global' and outcome.localized
        error = pose_error(outcome.result.T_world_cam, truth)
        assert is_correct(error.position_rel_height, error.rotation_deg)


def _perturbed(T, offset):
    """``T`` moved by ``offset``: world metres, then a rotation vector about the world axes."""
    turn, _ = cv2.Rodrigues(np.asarray(offset[3:], np.float64).reshape(3, 1))
    return RigidTransform.from_rotation_translation(turn @ T.R, T.t + offset[:3])


def test_two_estimates_of_a_pose_fuse_by_their_covariances():
    """Fused estimates of a known pose have the errors their covariance states.

    Monte Carlo: the fused errors' covariance is (C_a⁻¹ + C_b⁻¹)⁻¹, smaller than either's;
    the distance is χ² with 6 degrees of freedom; estimates 10 σ apart are not consistent.
    """
    truth = nadir_camera_pose(1.0, -2.0, 3.0, 40.0)
    rng = np.random.default_rng(5)
    C_a = np.diag(np.square([0.02, 0.01, 0.03, 0.004, 0.002, 0.01]))
    A = rng.normal(size=(6, 6))
    C_b = 1e-5 * (A @ A.T + 0.5 * np.eye(6))  # correlated, of about the same size
    errors, distances = [], []
    for _ in range(3000):
        T_a = _perturbed(truth, rng.multivariate_normal(np.zeros(6), C_a))
        T_b = _perturbed(truth, rng.multivariate_normal(np.zeros(6), C_b))
        fused = fused_pose(T_a, C_a, T_b, C_b)
        rotation = fused.T_world_cam.R @ truth.R.T
        errors.append(np.concatenate([fused.T_world_cam.t - truth.t, 0.5 * np.array([
            rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
            rotation[1, 0] - rotation[0, 1]])]))
        distances.append(fused.distance)
    expected = np.linalg.inv(np.linalg.inv(C_a) + np.linalg.inv(C_b))
    assert fused.covariance == pytest.approx(expected, rel=1e-6, abs=1e-12)
    measured = np.cov(np.array(errors).T)
    assert np.sqrt(np.diag(measured)) == pytest.approx(np.sqrt(np.diag(expected)), rel=0.06)
    assert np.all(np.diag(expected) < np.minimum(np.diag(C_a), np.diag(C_b)))
    assert np.mean(distances) == pytest.approx(6.0, rel=0.06)
    assert np.mean(np.array(distances) <= CHI2_6DOF_999) > 0.995
    apart = fused_pose(truth, C_a, _perturbed(truth, 10 * np.sqrt(np.diag(C_a))), C_a)
    assert not apart.consistent
