"""Map-anchored tracking: points followed with their map pixels, poses from them, re-anchors.

Views are rendered from the NEON orthophoto with exact poses (`experiments.Scene.wide`), so the
tracked points and poses are checked against known ground truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from feature_localizer.core.flight import FlightConfig, FlightLocalizer, Hints
from feature_localizer.core.footprint import apply_homography
from feature_localizer.core.ground_truth import pose_error
from feature_localizer.core.localizer import Localizer
from feature_localizer.core.prior import nadir_camera_pose
from feature_localizer.core.tracking import (
    AnchoredPoints,
    image_motion,
    MOTION_HALVINGS,
    percentile_95,
    reduced,
    rewarp_residual,
    spread_subset,
    TrackingConfig,
)
from feature_localizer.evaluation.criteria import is_correct, is_false_fix
from feature_localizer.evaluation.experiments import sample_image, Scene


@pytest.fixture(scope='module')
def scene() -> Scene:
    """The wide scene: the whole orthophoto as the map, one pixel per texel."""
    return Scene.wide(sample_image('yellowstone_forest.png'))


def _pose(scene: Scene, k: int):
    """Frame ``k`` of a slow pass: 1 cm and 0.5° a frame at 1.5× the map's GSD."""
    return nadir_camera_pose(-0.4 + 0.01 * k, 0.2 + 0.004 * k, scene.height_at_scale(1.5),
                             30.0 + 0.5 * k)


def _true_frame_xy(scene: Scene, truth, map_xy):
    """Where map pixels ``map_xy`` are seen in the view at ``truth``."""
    H = scene.map_view.homography_from(truth, scene.camera.K)  # frame → map
    return apply_homography(np.linalg.inv(H), map_xy)


def _counted(monkeypatch, name):
    """Count the calls of OpenCV's function ``name`` for the test: a list, an item a call."""
    import cv2

    calls = []
    original = getattr(cv2, name)

    def counted(*args, **kwargs):
        calls.append(name)
        return original(*args, **kwargs)

    monkeypatch.setattr(cv2, name, counted)
    return calls


def test_followed_points_stay_on_their_map_pixels_and_a_reanchor_comes_when_due(scene):
    first, second = _pose(scene, 0), _pose(scene, 1)
    rng = np.random.default_rng(3)
    frame_xy = rng.uniform([40, 40], [710, 440], size=(300, 2))
    H0 = scene.map_view.homography_from(first, scene.camera.K)
    points = AnchoredPoints(TrackingConfig(reanchor_every=2, min_points=30))
    points.anchor(scene.renderer.render(first), frame_xy, H0)
    followed = points.follow(scene.renderer.render(second))
    assert followed is not None
    tracked_xy, tracked_map_xy = followed
    assert len(tracked_xy) > 0.8 * len(frame_xy)  # the forward–backward check keeps most
    error = np.linalg.norm(tracked_xy - _true_frame_xy(scene, second, tracked_map_xy), axis=1)
    assert np.median(error) < 0.1 and np.percentile(error, 95) < 0.5
    assert not points.wants_anchor
    assert points.follow(scene.renderer.render(_pose(scene, 2))) is not None
    assert points.wants_anchor  # 2 frames: a re-anchor is due, though the points still follow
    assert points.follow(scene.renderer.render(_pose(scene, 3))) is not None


def test_points_followed_into_a_frame_of_another_exposure_stay_on_their_map_pixels(scene):
    """The camera's gain changed by 20 % since the anchor (auto-exposure; survey_30hz: ±15 %).

    Uncompensated, Lucas–Kanade kept 203 of the 300 points, with a median error of 0.25 px.
    """
    first, second = _pose(scene, 0), _pose(scene, 3)
    rng = np.random.default_rng(5)
    frame_xy = rng.uniform([40, 40], [710, 440], size=(300, 2))
    brighter = np.clip(scene.renderer.render(second).astype(np.float32) * 1.2, 0, 255)
    for gain, frame in ((1.0, scene.renderer.render(second)), (1.2, brighter.astype(np.uint8))):
        points = AnchoredPoints(TrackingConfig(min_points=30))
        points.anchor(scene.renderer.render(first), frame_xy,
                      scene.map_view.homography_from(first, scene.camera.K))
        followed = points.follow(frame)
        assert followed is not None, gain
        tracked_xy, tracked_map_xy = followed
        error = np.linalg.norm(tracked_xy - _true_frame_xy(scene, second, tracked_map_xy), axis=1)
        assert len(tracked_xy) > 0.8 * len(frame_xy), gain
        assert np.median(error) < 0.1 and np.percentile(error, 95) < 0.5, gain


def test_image_motion_measures_a_known_shift_and_turn_and_refuses_noise(scene):
    import cv2

    def measured(before, after, turn=False):  # on the images reduced as the tracker does
        return image_motion(reduced(before, MOTION_HALVINGS), reduced(after, MOTION_HALVINGS),
                            MOTION_HALVINGS, (before.shape[1], before.shape[0]), turn)

    frame = scene.renderer.render(_pose(scene, 0))
    height, width = frame.shape
    before = frame[40:height - 40, 80:width - 80]
    after = frame[40 + 24:height - 40 + 24, 80 - 52:width - 80 - 52]  # content moved (+52, −24)
    shift = measured(before, after)
    assert shift is not None
    assert shift[:2, :2] == pytest.approx(np.eye(2))
    assert shift[:2, 2] == pytest.approx([52.0, -24.0], abs=1.0)
    corners = np.array([[0.0, 0.0], [before.shape[1] - 1.0, before.shape[0] - 1.0]])
    for degrees in (-150.0, -40.0, 12.0, 95.0, 170.0):  # either side of the spectra's 180°
        centre = ((width - 1) / 2, (height - 1) / 2)
        truth = np.vstack([cv2.getRotationMatrix2D(centre, degrees, 1.0), [0.0, 0.0, 1.0]])
        truth[:2, 2] += (13.0, -7.0)
        turned = cv2.warpAffine(frame, truth[:2], (width, height))
        motion = measured(frame, turned, turn=True)
        assert motion is not None, degrees
        error = apply_homography(motion, corners) - apply_homography(truth, corners)
        assert np.abs(error).max() < 6.0, (degrees, error)  # within Lucas–Kanade's reach
    rng = np.random.default_rng(5)
    noise = [rng.integers(0, 256, before.shape, dtype=np.uint8) for _ in range(2)]
    assert measured(*noise) is None and measured(*noise, turn=True) is None


def test_a_prediction_off_by_more_than_lucas_kanade_reaches_is_followed_after_its_shift(scene):
    """The frame after a slow detection: the MAV moved on 80 px, and the prior did not know."""
    first = _pose(scene, 0)
    rng = np.random.default_rng(11)
    frame_xy = rng.uniform([60, 60], [690, 420], size=(300, 2))
    H0 = scene.map_view.homography_from(first, scene.camera.K)
    config = TrackingConfig()
    metres_per_px = scene.height_at_scale(1.5) / scene.camera.K[0, 0]
    moved = nadir_camera_pose(first.t[0] + 80 * metres_per_px, first.t[1], first.t[2], 30.0)
    later = scene.renderer.render(moved)
    shift = np.median(np.linalg.norm(
        _true_frame_xy(scene, moved, apply_homography(H0, frame_xy)) - frame_xy, axis=1))
    points = AnchoredPoints(config)
    assert shift > 2 * points.reach_px()  # beyond what the pyramid recovers from
    # unsure (the prior says it may be that far off): measured first; sure, and wrong
    # (predicted where it was): followed from the prediction, which fails, then measured
    for search_px in (3 * shift, 0.0):
        points.anchor(scene.renderer.render(first), frame_xy, H0)
        followed = points.follow(later, H0, search_px=search_px)
        assert followed is not None, search_px
        tracked_xy, tracked_map_xy = followed
        assert len(tracked_xy) > 0.6 * len(frame_xy)
        error = np.linalg.norm(tracked_xy - _true_frame_xy(scene, moved, tracked_map_xy),
                               axis=1)
        assert np.median(error) < 0.1 and np.percentile(error, 95) < 0.5


def test_a_camera_that_shakes_beyond_the_pyramid_is_measured_first_and_not_lost(scene,
                                                                                monkeypatch):
    """Each frame 30 px off its prediction, alternately (vibration), then on it again.

    The first miss costs a failed Lucas–Kanade pass before the shift is measured; the frames
    after it are measured first (the last prediction missed by more than Lucas–Kanade
    recovers from reliably), and once the prediction holds again, no longer.
    """
    flows = _counted(monkeypatch, 'calcOpticalFlowPyrLK')
    phases = _counted(monkeypatch, 'phaseCorrelate')
    metres_per_px = scene.height_at_scale(1.5) / scene.camera.K[0, 0]

    def shaken(k, px):
        smooth = _pose(scene, k)
        side = px * metres_per_px * (1 if k % 2 else -1)
        return nadir_camera_pose(smooth.t[0] + side, smooth.t[1] - side, smooth.t[2],
                                 30.0 + 0.5 * k)

    points = AnchoredPoints(TrackingConfig(reanchor_every=100))
    assert 30 * math.sqrt(2) > points.reach_px()
    frame_xy = np.random.default_rng(9).uniform([60, 60], [690, 420], size=(300, 2))
    points.anchor(scene.renderer.render(_pose(scene, 0)), frame_xy,
                  scene.map_view.homography_from(_pose(scene, 0), scene.camera.K))
    per_frame = []
    for k, px in ((1, 30), (2, 30), (3, 30), (4, 0), (5, 0)):
        truth = shaken(k, px)
        flows.clear()
        phases.clear()
        # predicted on the smooth path, as a constant-velocity prior would
        followed = points.follow(scene.renderer.render(truth), scene.map_view.homography_from(
            _pose(scene, k), scene.camera.K))
        assert followed is not None, k
        tracked_xy, map_xy = followed
        assert len(tracked_xy) > 0.6 * len(frame_xy)
        error = np.linalg.norm(tracked_xy - _true_frame_xy(scene, truth, map_xy), axis=1)
        assert np.median(error) < 0.1, k
        per_frame.append((len(flows), len(phases)))
    # Lucas–Kanade runs forward and backward: 2 calls a pass
    assert per_frame[0] == (4, 1)  # failed from the prediction, then measured
    assert per_frame[1] == per_frame[2] == (2, 1)  # measured first
    assert per_frame[3] == (2, 1)  # the last one missed: measured, and found on it
    assert per_frame[4] == (2, 0)  # the last one held: from the prediction


def test_a_frame_of_another_size_drops_the_track_and_one_the_points_miss_asks_for_an_anchor(
        scene):
    truth = _pose(scene, 0)
    frame = scene.renderer.render(truth)
    points = AnchoredPoints(TrackingConfig(min_points=30))
    points.anchor(frame, np.zeros((10, 2)), np.eye(3))
    assert not points.active  # too few to anchor on
    xy = np.random.default_rng(1).uniform([40, 40], [700, 400], size=(100, 2))
    points.anchor(frame, xy, np.eye(3))
    assert points.follow(frame[:200, :300].copy()) is None and not points.active
    points.anchor(frame, xy, np.eye(3))
    blank = np.full_like(frame, 128)  # nothing to track on: not followed, kept, anchor due
    assert not points.wants_anchor
    assert points.follow(blank) is None and points.active and points.wants_anchor
    followed = points.follow(frame, np.eye(3))  # the next frame, from the same anchor
    assert followed is not None and len(followed[0]) == len(xy)
    on_a_line = np.column_stack([np.linspace(40, 700, 100), np.full(100, 240.0)])
    points.anchor(frame, on_a_line, np.eye(3))
    assert points.follow(frame, np.eye(3)) is not None  # a prediction: the line is followed
    # without one, the last frame's homography is fitted from points on one line: there is none
    assert points.follow(frame) is None and not points.active
    with pytest.raises(ValueError, match='min_kept_share'):
        TrackingConfig(min_kept_share=1.5)
    with pytest.raises(ValueError, match='max_turn_deg'):
        TrackingConfig(max_turn_deg=0.0)


def test_tracked_frames_are_as_right_as_detected_ones_and_reanchor_at_the_minimum_rate(scene):
    """A slow pass at 20 Hz, tracked between detections against detection on every frame."""
    results = {}
    for tracking in (None, TrackingConfig(reanchor_every=5)):
        flight = FlightLocalizer(Localizer(scene.map_view, scene.camera, 'ORB'),
                                 FlightConfig(tracking=tracking), cache_dir='')
        modes, errors, anchor_covariance = [], [], None
        for k in range(16):
            truth = _pose(scene, k)
            height = float(truth.t[2])
            stamp = 0.05 * k + (2.0 if k >= 12 else 0.0)  # a 2 s gap before frame 12
            outcome = flight.localize(scene.renderer.render(truth), stamp,
                                      Hints(truth.R, 2.0, height, 0.02 * height))
            modes.append(outcome.mode)
            assert outcome.localized, (k, outcome.result.failure)
            error = pose_error(outcome.result.T_world_cam, truth)
            assert not is_false_fix(error.position_rel_height, error.rotation_deg)
            assert is_correct(error.position_rel_height, error.rotation_deg), k
            covariance = outcome.result.covariance
            assert covariance is not None  # the same covariance as detected ...
            if outcome.mode == 'track':  # ... with the anchoring fix's error added to it
                assert np.linalg.eigvalsh(covariance.covariance - anchor_covariance).min() > 0
            else:
                anchor_covariance = covariance.covariance
            errors.append(error.position_rel_height)
        results[tracking is not None] = (modes, np.sqrt(np.mean(np.square(errors))))
        # each re-anchor on a track fuses its pose with the points' (not the first fix's,
        # nor the one after the gap, which dropped the points)
        reanchors = [k for k in range(1, 16) if modes[k] != 'track' and k != 12]
        assert flight.counts.anchors_fused == (len(reanchors) if tracking else 0)
    detected_modes, detected_rmse = results[False]
    tracked_modes, tracked_rmse = results[True]
    assert 'track' not in detected_modes
    assert tracked_modes.count('track') >= 10
    # never more than 5 tracked frames in a row: then a detection re-anchors
    run = longest = 0
    for mode in tracked_modes:
        run = run + 1 if mode == 'track' else 0
        longest = max(longest, run)
    assert longest == 5
    assert tracked_modes[12] != 'track'  # after the gap: detected, not tracked
    assert tracked_rmse <= 1.5 * detected_rmse


def test_points_followed_through_a_turn_do_not_drift_from_their_map_pixels(scene):
    """30 frames turning 3° a frame (90° in all): no drift from the points' map pixels.

    Each is tracked from the anchor, warped by the prediction (here the frame before's true
    homography, as a constant-position prior would give), so a point's error stays one
    tracking error, however far the view turned.
    """
    def pose(k):
        return nadir_camera_pose(-0.3 + 0.004 * k, 0.1, scene.height_at_scale(1.5), 10.0 + 3.0 * k)

    def to_map(k):
        return scene.map_view.homography_from(pose(k), scene.camera.K)

    rng = np.random.default_rng(7)
    frame_xy = rng.uniform([40, 40], [710, 440], size=(600, 2))
    points = AnchoredPoints(TrackingConfig(reanchor_every=100, max_points=300,
                                           min_kept_share=0.2))
    points.anchor(scene.renderer.render(pose(0)), frame_xy, to_map(0))
    medians = []
    for k in range(1, 31):
        followed = points.follow(scene.renderer.render(pose(k)), to_map(k - 1))
        assert followed is not None, k
        tracked_xy, map_xy = followed
        assert 30 <= len(tracked_xy) <= 300  # the anchor kept at most max_points
        medians.append(float(np.median(np.linalg.norm(
            tracked_xy - _true_frame_xy(scene, pose(k), map_xy), axis=1))))
    assert max(medians) < 0.2
    assert np.mean(medians[-10:]) < 1.2 * np.mean(medians[:10])  # no drift as it turns


def test_rewarp_residual_measures_a_known_shift_turn_and_scale():
    """What is left between two warps: shift (px) and ‖J − I‖₂ at the corners and centre."""
    def shifted(x, y, H):
        return np.array([[1.0, 0.0, x], [0.0, 1.0, y], [0.0, 0.0, 1.0]]) @ H

    base = shifted(40.0, -25.0, np.diag([1.3, 1.3, 1.0]))  # any earlier warp
    assert rewarp_residual(base, base, 752, 480) == pytest.approx((0.0, 0.0), abs=1e-9)
    assert rewarp_residual(base, shifted(5.0, -3.0, base), 752, 480) == pytest.approx(
        (np.hypot(5.0, -3.0), 0.0), abs=1e-9)
    theta = np.radians(1.0)  # about the origin: the far corner moves most
    turn = np.array([[np.cos(theta), -np.sin(theta), 0.0], [np.sin(theta), np.cos(theta), 0.0],
                     [0.0, 0.0, 1.0]])
    shift, distortion = rewarp_residual(base, turn @ base, 752, 480)
    assert distortion == pytest.approx(2 * np.sin(theta / 2))  # ‖R − I‖₂
    assert shift == pytest.approx(2 * np.sin(theta / 2) * np.hypot(751, 479))
    shift, distortion = rewarp_residual(base, np.diag([1.02, 1.02, 1.0]) @ base, 752, 480)
    assert distortion == pytest.approx(0.02) and shift == pytest.approx(0.02 * np.hypot(751, 479))
    # a warp by a singular homography compares with nothing: never used again
    assert rewarp_residual(np.zeros((3, 3)), base, 752, 480) == (np.inf, np.inf)


def test_a_warp_used_again_follows_the_points_as_well_as_one_for_every_frame(scene, monkeypatch):
    """A slow pass (0.5° a frame): the anchor's warp serves several frames, nearly as well."""
    warps = _counted(monkeypatch, 'warpPerspective')

    def to_map(k):
        return scene.map_view.homography_from(_pose(scene, k), scene.camera.K)

    frame_xy = np.random.default_rng(5).uniform([40, 40], [710, 440], size=(300, 2))
    frames = [scene.renderer.render(_pose(scene, k)) for k in range(13)]
    errors, warped = {}, {}
    for distortion in (0.0, 0.02):
        points = AnchoredPoints(TrackingConfig(reanchor_every=100,
                                               max_rewarp_distortion=distortion))
        points.anchor(frames[0], frame_xy, to_map(0))
        warps.clear()
        errors[distortion] = []
        for k in range(1, 13):
            followed = points.follow(frames[k], to_map(k))
            assert followed is not None, (distortion, k)
            tracked_xy, map_xy = followed
            assert len(tracked_xy) > 0.8 * len(frame_xy)
            errors[distortion].append(float(np.median(np.linalg.norm(
                tracked_xy - _true_frame_xy(scene, _pose(scene, k), map_xy), axis=1))))
        warped[distortion] = len(warps)
    assert warped[0.0] == 12  # one warp a frame
    assert warped[0.02] <= 6  # 0.5° a frame: a warp serves two or more
    # what is left of the turn (up to 1°) costs a few hundredths of a pixel, no more (it moves
    # the edge of the 19 px window by up to 0.19 px: 2.4 × the fresh warps' mean error)
    assert max(errors[0.0]) < 0.05 and max(errors[0.02]) < 0.08
    assert np.mean(errors[0.0]) < 0.03 and np.mean(errors[0.02]) < 0.05


def test_points_that_leave_the_view_do_not_count_as_lost(scene):
    """A pass that carries two thirds of the anchored points out of the frame.

    The kept share (`TrackingConfig.min_kept_share`, 0.4) is of the points still in view: the
    track goes on while the others leave, on the points that stay, exactly; a frame the points
    cannot be found in (blank) still loses it.
    """
    step_m = 25.0 * 1.5 * scene.map_view.gsd_m  # 25 frame pixels a frame, sideways

    def pose(k):
        return nadir_camera_pose(-0.3 + step_m * k, 0.1, scene.height_at_scale(1.5), 0.0)

    def to_map(k):
        return scene.map_view.homography_from(pose(k), scene.camera.K)

    rng = np.random.default_rng(3)
    frame_xy = rng.uniform([20, 20], [730, 460], size=(300, 2))
    points = AnchoredPoints(TrackingConfig())
    anchor = scene.renderer.render(pose(0))
    points.anchor(anchor, frame_xy, to_map(0))
    for k in range(1, 21):  # 500 px: about a third of the points still in view
        followed = points.follow(scene.renderer.render(pose(k)), to_map(k))
        assert followed is not None, k
        tracked_xy, map_xy = followed
        error = np.linalg.norm(tracked_xy - _true_frame_xy(scene, pose(k), map_xy), axis=1)
        assert np.median(error) < 0.2, k
    assert len(tracked_xy) < 0.4 * len(frame_xy)  # fewer than the share of all anchored
    assert points.follow(np.zeros_like(anchor), to_map(21)) is None  # not followed: the
    assert points.active and points.wants_anchor  # caller drops them or tries the next frame


def test_points_a_frame_hides_are_tried_again_in_the_next_and_come_back(scene):
    """A blank strip that widens by a sixth of the frame each frame (a blur, a shadow), then goes.

    The points under it fail the forward–backward check in those frames, but they are tracked
    from the anchor, not from the last frame, so they are kept and tried again: once the strip
    is gone they all follow. No re-anchor falls due while more than
    `TrackingConfig.min_kept_share` (0.2) follow; a frame that hides more is missed (None),
    with a re-anchor due, and the next frame is followed from the same anchor. The points that
    are followed stay exact.
    """
    frame_xy = np.random.default_rng(11).uniform([20, 20], [730, 460], size=(300, 2))
    frames = [scene.renderer.render(_pose(scene, k)) for k in range(8)]
    points = AnchoredPoints(TrackingConfig(reanchor_every=100))
    points.anchor(frames[0], frame_xy, scene.map_view.homography_from(_pose(scene, 0),
                                                                      scene.camera.K))
    width = frames[0].shape[1]
    shares, due = [], []
    for k, blank in enumerate((1, 2, 3, 4, 0, 5.5, 0), start=1):  # sixths of the frame
        frame = frames[k].copy()
        frame[:, :int(blank * width / 6)] = int(frames[k].mean())  # its mean: the gain stays
        followed = points.follow(frame, scene.map_view.homography_from(_pose(scene, k),
                                                                         scene.camera.K))
        due.append(points.wants_anchor)
        if followed is None:
            shares.append(0.0)
            continue
        tracked_xy, map_xy = followed
        error = np.linalg.norm(tracked_xy - _true_frame_xy(scene, _pose(scene, k), map_xy),
                               axis=1)
        assert np.median(error) < 0.1, k
        shares.append(len(tracked_xy) / len(frame_xy))
    assert np.all(np.diff(shares[:4]) < 0) and shares[3] < 0.5  # hidden, more and more
    assert shares[4] > 0.95 and shares[6] > 0.95  # back once the strip is gone
    assert shares[5] == 0.0 and due == [False] * 5 + [True, True]  # a frame missed: re-anchor


def _probe(constants, settings):
    """A detector for `BackgroundDetection` that says where, how and from what it was built."""
    import os

    if settings == 'end the process while building':
        os._exit(3)
    built = _probe_builds.append(settings) or len(_probe_builds)

    def detect(item):
        if item == 'end the process':
            os._exit(3)
        return os.getpid(), os.getpriority(os.PRIO_PROCESS, 0), constants, settings, built, item

    return detect


_probe_builds = []  # in the detection process


def test_the_re_anchoring_process_runs_at_a_lower_priority_and_rebuilds_for_new_settings():
    import os

    from feature_localizer.core.background_detection import (
        BACKGROUND_NICENESS,
        BackgroundDetection,
    )

    background = BackgroundDetection(_probe, 'the map')
    seen = []
    try:
        for item, settings in (('frame 1', 'ORB'), ('frame 2', 'ORB'), ('frame 3', 'SIFT')):
            background.start(item, settings)
            assert background.pending
            done = background.poll(wait=True)
            assert done is not None and done[0] == item and not background.pending
            seen.append(done[1])
    finally:
        background.close()
    own = os.getpriority(os.PRIO_PROCESS, 0)
    assert {pid for pid, *_ in seen} != {os.getpid()} and len({pid for pid, *_ in seen}) == 1
    assert all(niceness == min(19, own + BACKGROUND_NICENESS) for _, niceness, *_ in seen)
    assert [rest for _, _, *rest in seen] == [['the map', 'ORB', 1, 'frame 1'],
                                              ['the map', 'ORB', 1, 'frame 2'],
                                              ['the map', 'SIFT', 2, 'frame 3']]
    assert os.getpriority(os.PRIO_PROCESS, 0) == own and not _probe_builds  # not here


def test_a_prepared_re_anchoring_process_has_built_its_detector_before_the_first_detection():
    """`prepare` starts the process and builds there, for its settings, without a detection."""
    from feature_localizer.core.background_detection import BackgroundDetection

    background = BackgroundDetection(_probe, 'the map')
    try:
        background.prepare('SIFT')
        assert not background.pending  # nothing to take: no detection was asked for
        background.start('frame 1', 'ORB')
        first = background.poll(wait=True)
        background.start('frame 2', 'ORB')
        second = background.poll(wait=True)
    finally:
        background.close()
    assert first is not None and second is not None
    # built for SIFT by prepare, then for ORB by frame 1 (the second build), kept for frame 2
    assert first[1][3:] == ('ORB', 2, 'frame 1') and second[1][3:] == ('ORB', 2, 'frame 2')
    assert first[1][0] == second[1][0]  # one process
    assert not _probe_builds  # not here


def test_a_re_anchoring_process_that_ended_while_idle_is_started_again_for_the_next():
    """No detection was lost when it ended (here: while it prepared), so none is reported."""
    import concurrent.futures

    from feature_localizer.core.background_detection import BackgroundDetection

    background = BackgroundDetection(_probe, 'the map')
    try:
        preparing = background.prepare('end the process while building')
        concurrent.futures.wait([preparing])  # done once the executor knows it is broken
        assert isinstance(preparing.exception(), concurrent.futures.process.BrokenProcessPool)
        background.start('frame 1', 'ORB')  # not the broken one's BrokenProcessPool
        done = background.poll(wait=True)
    finally:
        background.close()
    assert done is not None and done[0] == 'frame 1' and done[1][3:] == ('ORB', 1, 'frame 1')


def test_a_flight_localizer_starts_its_re_anchoring_process_when_prepared(scene):
    """Background re-anchoring: `prepare_reanchoring` starts a process before any frame."""
    import multiprocessing

    before = set(multiprocessing.active_children())
    in_order = _flight(scene, TrackingConfig())
    in_order.prepare_reanchoring()
    assert set(multiprocessing.active_children()) == before  # nothing to start
    flight = _flight(scene, TrackingConfig(background=True))
    try:
        flight.prepare_reanchoring()
        started = set(multiprocessing.active_children()) - before
        assert len(started) == 1
    finally:
        flight.close()
        in_order.close()
    assert not any(process.is_alive() for process in started)


def test_a_re_anchoring_process_that_ends_is_reported_once_and_another_started():
    from feature_localizer.core.background_detection import (
        BackgroundDetection,
        DetectionProcessError,
    )

    background = BackgroundDetection(_probe, None)
    try:
        background.start('frame 1', 'ORB')
        done = background.poll(wait=True)
        assert done is not None
        first_pid = done[1][0]
        background.start('end the process', 'ORB')
        with pytest.raises(DetectionProcessError, match='the detection process ended'):
            background.poll(wait=True)
        assert not background.pending
        background.start('frame 2', 'ORB')
        done = background.poll(wait=True)
    finally:
        background.close()
    assert done is not None and done[0] == 'frame 2' and done[1][0] != first_pid


def test_spread_subset_takes_every_part_of_the_frame_before_a_crowded_one():
    rng = np.random.default_rng(2)
    crowded = rng.uniform([0, 0], [90, 80], size=(900, 2))  # one cell of 8 × 6
    elsewhere = rng.uniform([100, 0], [752, 480], size=(100, 2))  # the other cells
    xy = np.vstack([crowded, elsewhere])
    kept = spread_subset(xy, (752, 480), 200)
    assert len(kept) == 200 and len(set(kept.tolist())) == 200
    cells = {(int(x * 8 / 752), int(y * 6 / 480)) for x, y in xy}
    kept_cells = {(int(x * 8 / 752), int(y * 6 / 480)) for x, y in xy[kept]}
    assert kept_cells == cells  # every part with points keeps some
    assert np.sum(kept >= 900) == 100  # the sparse points are all kept before the crowd's
    assert np.array_equal(spread_subset(xy[:50], (752, 480), 200), np.arange(50))


def test_a_shrunken_spread_asks_for_a_reanchor(scene):
    frame = scene.renderer.render(_pose(scene, 0))
    xy = np.random.default_rng(4).uniform([40, 40], [700, 400], size=(100, 2))
    points = AnchoredPoints(TrackingConfig(min_spread_share=0.7))
    points.anchor(frame, xy, np.eye(3))
    assert points.follow(frame) is not None
    points.keep_inliers(np.ones(100, bool), 0.8)  # the first tracked frame's spread
    assert points.follow(frame) is not None
    points.keep_inliers(np.ones(100, bool), 0.72)  # 0.9 of it: nothing to do
    assert not points.wants_anchor_soon
    points.keep_inliers(np.ones(100, bool), 0.6)  # 0.75 of it: still enough, ...
    assert points.follow(frame) is not None
    assert not points.wants_anchor
    assert points.wants_anchor_soon  # ... but past halfway: a background re-anchor starts
    points.keep_inliers(np.ones(100, bool), 0.5)  # 0.625 of it: a re-anchor is due
    assert points.wants_anchor


def _flight(scene, tracking):
    return FlightLocalizer(Localizer(scene.map_view, scene.camera, 'ORB'),
                           FlightConfig(tracking=tracking), cache_dir='')


def _hints(truth):
    height = float(truth.t[2])
    return Hints(truth.R, 2.0, height, 0.02 * height)


def test_a_frame_out_of_order_or_repeated_is_dropped_and_a_new_time_line_drops_the_track(scene):
    flight = _flight(scene, TrackingConfig())
    frames = [scene.renderer.render(_pose(scene, k)) for k in range(4)]
    for k in range(3):
        assert flight.localize(frames[k], 0.05 * k, _hints(_pose(scene, k))).localized
    late = flight.localize(frames[3], 0.07, _hints(_pose(scene, 3)))  # before the last (0.10)
    assert not late.localized and late.result.check == 'stamp'
    again = flight.localize(frames[2], 0.15, _hints(_pose(scene, 2)))  # the same image again
    assert not again.localized and again.result.check == 'repeat'
    assert flight.counts.dropped == {'stamp': 1, 'repeat': 1}
    assert flight.localize(frames[3], 0.2, _hints(_pose(scene, 3))).mode == 'track'
    assert flight.counts.time_jumps == 0
    looped = flight.localize(frames[0], -10.0, _hints(_pose(scene, 0)))  # the replay looped
    assert flight.counts.time_jumps == 1 and looped.mode == 'global' and looped.localized


def test_reanchoring_in_the_background_gives_every_frame_a_tracked_pose(scene):
    """A re-anchor due every 3 frames runs on a second thread; every frame gets a pose."""
    flight = _flight(scene, TrackingConfig(reanchor_every=3, background=True))
    modes = []
    k = 0
    while flight.counts.reanchored < 2:  # until two background detections were anchored on
        assert k < 200, modes
        truth = _pose(scene, k)
        outcome = flight.localize(scene.renderer.render(truth), 0.05 * k, _hints(truth))
        assert outcome.localized, (k, outcome.result.failure)
        error = pose_error(outcome.result.T_world_cam, truth)
        assert is_correct(error.position_rel_height, error.rotation_deg), k
        modes.append(outcome.mode)
        k += 1
    flight.close()
    # the global fix anchors provisionally: the next frames are tracked from it while a
    # prior-aided detection re-anchors, and from then on nothing waits for a detection
    assert modes[0] == 'global' and set(modes[1:]) == {'track'}
    assert flight.counts.reanchor_failed == 0


def _modes_of_slow_pass(scene, tracking, frames):
    """Fly the first ``frames`` of the slow pass: each frame's mode, every one localized right."""
    flight = _flight(scene, tracking)
    modes = []
    for k in range(frames):
        truth = _pose(scene, k)
        outcome = flight.localize(scene.renderer.render(truth), 0.05 * k, _hints(truth))
        assert outcome.localized, (tracking, k, outcome.result.failure)
        error = pose_error(outcome.result.T_world_cam, truth)
        assert is_correct(error.position_rel_height, error.rotation_deg), (tracking, k)
        modes.append(outcome.mode)
    flight.close()
    return modes


def test_a_global_fix_is_re_anchored_at_once_in_order_and_tracked_from_in_the_background(scene):
    """In order, the frame after a global fix is detected with its prior (and anchors)."""
    assert _modes_of_slow_pass(scene, TrackingConfig(background=False), 4) == [
        'global', 'prior', 'track', 'track']
    assert _modes_of_slow_pass(scene, TrackingConfig(background=True), 4) == [
        'global', 'track', 'track', 'track']


def test_a_fix_too_uncertain_to_anchor_on_for_long_is_detected_again_on_the_next_frame(scene):
    """A fix whose position σ is over `max_anchor_sigma_rel_height` anchors provisionally."""
    assert _modes_of_slow_pass(scene, TrackingConfig(), 5) == [
        'global', 'prior', 'track', 'track', 'track']
    # 1e-6 of the height: no fix is sure enough, each anchors provisionally
    assert _modes_of_slow_pass(scene, TrackingConfig(max_anchor_sigma_rel_height=1e-6), 5) == [
        'global', 'prior', 'prior', 'prior', 'prior']


def test_a_turn_the_prior_is_unsure_of_is_measured_and_followed(scene):
    """The frame after a slow detection in a yaw turn: turned 70° since, the prior unaware."""
    first = _pose(scene, 0)
    rng = np.random.default_rng(13)
    frame_xy = rng.uniform([60, 60], [690, 420], size=(300, 2))
    H0 = scene.map_view.homography_from(first, scene.camera.K)
    turned = nadir_camera_pose(first.t[0] + 0.02, first.t[1], first.t[2], 100.0)
    later = scene.renderer.render(turned)
    points = AnchoredPoints(TrackingConfig())
    points.anchor(scene.renderer.render(first), frame_xy, H0)
    assert points.follow(later, H0, search_deg=3.0) is None  # sure of its heading: lost
    points.anchor(scene.renderer.render(first), frame_xy, H0)
    followed = points.follow(later, H0, search_deg=90.0)
    assert followed is not None
    tracked_xy, tracked_map_xy = followed
    assert len(tracked_xy) > 0.3 * len(frame_xy)  # a turned frame shares part of the view
    error = np.linalg.norm(tracked_xy - _true_frame_xy(scene, turned, tracked_map_xy), axis=1)
    assert np.median(error) < 0.1 and np.percentile(error, 95) < 0.5


def test_points_that_cannot_be_followed_are_counted_and_the_frame_is_detected(scene):
    """A blank frame (a lens cap, a camera fault) after an anchor: counted, never a pose."""
    flight = FlightLocalizer(Localizer(scene.map_view, scene.camera, 'ORB'), cache_dir='')
    for k in range(3):  # a global search, a prior-aided detection that anchors, a tracked frame
        truth = _pose(scene, k)
        outcome = flight.localize(scene.renderer.render(truth), 0.05 * k)
        assert outcome.localized, (k, outcome.result.failure)
    assert outcome.mode == 'track' and flight.counts.track_lost == 0
    blank = np.full_like(scene.renderer.render(_pose(scene, 3)), 128)
    outcome = flight.localize(blank, 0.15)
    assert flight.counts.track_lost == 1
    assert outcome.mode == 'prior' and not outcome.localized  # detected instead, and no fix


def test_in_the_background_a_frame_the_points_miss_fails_alone_and_the_track_goes_on(scene):
    """The same blank frame in a node (`TrackingConfig.background`): no detection waited for.

    It fails with check ``track`` in the time of a tracked frame, the points are kept, and
    the sharp frames after it are tracked (from the old anchor, or the re-anchor that the
    miss made due), every pose correct.
    """
    flight = _flight(scene, TrackingConfig(background=True))
    try:
        for k in range(3):  # a global fix, tracked frames while it is re-anchored
            truth = _pose(scene, k)
            assert flight.localize(scene.renderer.render(truth), 0.05 * k,
                                   _hints(truth)).localized, k
        blank = np.full_like(scene.renderer.render(_pose(scene, 3)), 128)
        missed = flight.localize(blank, 0.15, _hints(_pose(scene, 3)))
        assert missed.mode == 'track' and not missed.localized
        assert missed.result.check == 'track' and flight.counts.track_lost == 1
        detections = flight.counts.modes['prior'] + flight.counts.modes['global']
        for k in range(4, 8):
            truth = _pose(scene, k)
            outcome = flight.localize(scene.renderer.render(truth), 0.05 * k, _hints(truth))
            assert outcome.mode == 'track' and outcome.localized, (k, outcome.result.failure)
            error = pose_error(outcome.result.T_world_cam, truth)
            assert is_correct(error.position_rel_height, error.rotation_deg), k
        # no detection in the foreground after the miss
        assert flight.counts.modes['prior'] + flight.counts.modes['global'] == detections
    finally:
        flight.close()


def test_percentile_95_is_numpys():
    rng = np.random.default_rng(5)
    for count in (1, 2, 3, 20, 21, 300):
        values = rng.exponential(1.0, count)
        assert percentile_95(values) == pytest.approx(np.percentile(values, 95), rel=1e-12)
