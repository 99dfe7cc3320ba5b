"""Flight mode: localize each frame with what the MAV already knows about it.

`FlightLocalizer` drives the same stages as frame mode (`Localizer.pose_from_match`: the
decomposition, the plane refinement, the covariance and the integrity checks) with two stages of
its own in front, in the manner of the Mars 2020 Lander Vision System (Johnson et al. 2017,
"The Lander Vision System for Mars 2020 entry descent and landing", AAS 17-038), which warps
each descent image onto the map with its state estimate and searches only the predicted window:

normalize
    The frame is warped by the homography its prior predicts onto the map's image plane: at the
    map's heading, without tilt, and at the coarser of the two ground sampling distances (a
    frame finer than the map is Gaussian-filtered and shrunk; a coarser one is matched against
    the pyramid level no finer than itself, `map_index.MapIndex.level_for`). The matcher sees
    about 1× scale, 0° rotation and no perspective whatever the MAV does.
window
    Only the level's features inside the predicted footprint, grown by a margin of
    ``window_sigmas`` of the prior's uncertainty, take part; their number does not grow with
    the map.

The result is then **gated**: the innovation (measured minus prior position and yaw, against
the sum of both covariances) must pass a χ² test, else the frame fails with check ``gate``.
Without a prior, or after ``lost_after`` failures in a row, a **global search** matches the
frame against whole levels of the pyramid, so a first fix works at any height the pyramid
spans. Every frame reports the mode it ran in: ``prior`` (windowed), ``global`` (no prior had
been given or found yet) or ``lost`` (the track was lost; searching again).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.background_detection import (
    BackgroundDetection,
    DetectionProcessError,
)
from feature_localizer.core.features import FeatureAlgorithm, Features, to_gray_uint8
from feature_localizer.core.footprint import (
    apply_homography,
    clipped_to_half_plane,
    frame_corners,
)
from feature_localizer.core.homography import estimate_homography
from feature_localizer.core.image_array import ImageArray
from feature_localizer.core.integrity import protection_level
from feature_localizer.core.localizer import (
    FeatureMatch,
    LocalizationResult,
    Localizer,
    MatchSpace,
    StageTimer,
)
from feature_localizer.core.map_index import (
    CELL_SIDE,
    level_scale_matrix,
    MapIndex,
    MapLevel,
    shrink,
)
from feature_localizer.core.matching import DescriptorMatcher, MatcherConfig
from feature_localizer.core.pose_fusion import fused_pose
from feature_localizer.core.prior import innovation, MotionModel, Prior, PriorError, TrackPredictor
from feature_localizer.core.rigid_transform import FloatArray, RigidTransform
from feature_localizer.core.tracking import AnchoredPoints, is_trackable_step, TrackingConfig

#: The modes a frame can be localized in (`FlightResult.mode`): ``track`` from the points of
#: the last detection followed into it (`tracking`), when tracking is on.
FLIGHT_MODES = ('prior', 'global', 'lost', 'track')
#: The localizing nodes' and commands' modes: the thesis's stateless one, and this one.
LOCALIZER_MODES = ('frame', 'flight')
#: Checks flight mode adds to the stages' and integrity's (`LocalizationResult.check`):
#: ``stamp`` and ``repeat`` drop a frame out of order or identical to the one before;
#: ``track``: with `TrackingConfig.background`, the points did not follow into the frame.
FLIGHT_CHECKS = ('prior', 'window', 'gate', 'stamp', 'repeat', 'track')
#: Integrity checks (`integrity.CHECKS`) that fault the frame, not the points tracked into it:
#: a motion-blurred frame fails the blur check whatever its pose, so a tracked frame failing
#: it is not detected again, and the track goes on (`FlightLocalizer._tracked`). On
#: survey_30hz_shaky (SIFT, 2026-12-24) 12 tracked frames failed it; each dropped the points
#: and cost two detections, the frame's (which failed the same check) and the next frame's:
#: 0.4–0.9 s in a node, 12–27 frames of a 30 Hz camera not taken.
FRAME_FAULTS = ('blur',)
#: A frame stamped up to this many seconds before the last one came out of order, and is
#: dropped; further back, the stream's time line started again (a replay looping): the track
#: is dropped and the frame localized.
OUT_OF_ORDER_S = 1.0
#: χ² with 4 degrees of freedom (x, y, z, yaw) at 99.9 %.
CHI2_4DOF_999 = 18.467
#: A normalized view larger than this many frames' pixels is refused (a prior far off nadir).
MAX_VIEW_AREA_FRAMES = 6.0
#: Border around the warped frame in its view, pixels (detectors skip an image's edge).
VIEW_PAD = 32
#: At most this many map features take part in a window (the strongest): a weak prior's
#: window over a dense level would otherwise cost more than it can gain.
MAX_WINDOW_FEATURES = 20000
#: ... and at most this many per feature of the view: the window's footprint holds about as
#: many as the view (the level's density is the frame's), so this leaves room for a margin of
#: the prior's uncertainty, and keeps the matching cost the view's, not the window's.
WINDOW_FEATURES_PER_VIEW_FEATURE = 4
#: A frame's part whose ground is sampled more than this many times coarser than at its centre
#: (a far edge near the horizon) is left out of the view (`ground_facing_part`).
MAX_OBLIQUE_STRETCH = 4.0
#: Smallest radius of guided matching, level pixels: a keypoint's own localisation error, and
#: its octave's, however certain the prior.
MIN_GUIDE_RADIUS = 8.0
#: Step of the frame's turns in a global search for an algorithm that is not rotation
#: invariant, degrees: upright SURF holds to about ±15° of yaw.
GLOBAL_TURN_STEP_DEG = 30.0
#: A global-search candidate localized with at least this many inliers ends the search: the
#: scales (and turns) after it are not tried. Measured with SIFT on every 15th frame of the
#: envelope (416 m → 52 m) and every 150th of survey_30hz: every scale's candidate localized
#: nearly always, the first with 216–1100 inliers and within 0.2 % of height of the best, and
#: the search took a fifth of the time (one scale of five).
GLOBAL_ENOUGH_INLIERS = 100
#: A view with fewer pixels than this share of the frame's (a frame much finer than the map,
#: shrunk to its GSD) is matched magnified this many times, and so is its window of the map
#: (`magnified_features`): a 188 × 120 px view holds too few features at the detectors' finest
#: scale and ORB's 31 px patch.
SMALL_VIEW_SHARE = 0.25
SMALL_VIEW_MAGNIFICATION = 2
#: A level with more features than this is searched with FLANN, not brute force. Measured on
#: global searches of every 150th frame of survey_30hz (levels of 22 000 features): SIFT's took
#: 580-710 ms by brute force and 120-150 ms with FLANN (its index built once, 200 ms more the
#: first time), ORB's 370-460 and 240-300 ms, every frame localized, its error against the
#: ground truth within 0.01 % of height of brute force's (ORB 0.07 %); envelope's alike.
FLANN_ABOVE = 5000


def check_mode(mode: str) -> str:
    """Return ``mode`` if it is one of `LOCALIZER_MODES`, else raise ValueError saying so."""
    if mode not in LOCALIZER_MODES:
        raise ValueError(f"unknown mode '{mode}'; known: {', '.join(LOCALIZER_MODES)}")
    return mode


@dataclass(frozen=True)
class FlightConfig:
    """Settings of flight mode.

    Attributes
    ----------
    window_sigmas : float
        The window's margin around the predicted footprint, in σ of the prior.
    gate_chi2 : float
        Largest accepted squared Mahalanobis innovation (x, y, z, yaw).
    lost_after : int
        Consecutive failed prior-aided frames after which the track is dropped.
    global_scales : tuple of float
        Frame/map GSD ratios the global search tries (levels of the pyramid), without a
        height to tell it which.
    motion : MotionModel
        How the track's prediction loses certainty.
    tracking : TrackingConfig or None
        Follow a fix's inliers into the next frames instead of detecting (None: detect every
        frame).

    """

    window_sigmas: float = 3.0
    gate_chi2: float = CHI2_4DOF_999
    lost_after: int = 3
    global_scales: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0, 8.0)
    motion: MotionModel = field(default_factory=MotionModel)
    tracking: TrackingConfig | None = field(default_factory=TrackingConfig)

    def __post_init__(self) -> None:
        """Refuse settings outside their ranges."""
        if self.window_sigmas <= 0 or self.gate_chi2 <= 0:
            raise ValueError('window_sigmas and gate_chi2 must be positive')
        if self.lost_after < 1:
            raise ValueError('lost_after must be ≥ 1')
        if not self.global_scales or min(self.global_scales) <= 0:
            raise ValueError('global_scales must be positive ratios')


@dataclass(frozen=True)
class Hints:
    """What sensors say about a frame: attitude (an IMU's) and height (a rangefinder's)."""

    R_world_cam: FloatArray | None = None
    sigma_tilt_deg: float = 2.0
    height_m: float | None = None
    sigma_height_m: float = 0.05


@dataclass(frozen=True)
class FlightResult:
    """One frame of flight mode."""

    result: LocalizationResult
    mode: str
    #: The prior the frame was matched with (None in a global search).
    prior: Prior | None = None
    #: The pyramid level matched against.
    level: int | None = None
    #: Squared Mahalanobis innovation of a pose against the prior (None without either).
    innovation: float | None = None

    @property
    def localized(self) -> bool:
        """Whether the frame gave a fix."""
        return self.result.localized


@dataclass
class FlightCounts:
    """What flight mode did, frame by frame, since it was made or reset."""

    modes: dict[str, int] = field(default_factory=lambda: {m: 0 for m in FLIGHT_MODES})
    #: Fixes the gate rejected.
    gated: int = 0
    #: Tracked frames that failed (then detected, unless they failed one of `FRAME_FAULTS`).
    track_failed: int = 0
    #: Frames into which the points could not be followed: in order a detection then ran on
    #: the frame; in the background the frame failed, and a re-anchor fell due.
    track_lost: int = 0
    #: Re-anchors detected in the background and anchored on (`TrackingConfig.background`).
    reanchored: int = 0
    #: ... and those that gave no fix: a disagreement with the track (gated: the track is
    #: dropped and the next frame detected) or a failed detection (tried again next frame).
    reanchor_failed: int = 0
    #: Re-anchors due in order whose detection failed: the frame was tracked from the old
    #: anchor instead (`FlightLocalizer._detected`).
    reanchor_tracked: int = 0
    #: Priors and hints refused (outside the map, not usable), and why.
    refused: dict[str, int] = field(default_factory=dict)
    #: Frames dropped unlocalized (`FLIGHT_CHECKS` ``stamp``, ``repeat``), by check.
    dropped: dict[str, int] = field(default_factory=dict)
    #: Times the stream's time line started again (`OUT_OF_ORDER_S`): the track was dropped.
    time_jumps: int = 0
    #: Anchors whose pose was fused with the old points' pose of the same frame
    #: (`FlightLocalizer._anchor`).
    anchors_fused: int = 0

    def refuse(self, reason: str) -> None:
        """Count a refused prior or hint."""
        self.refused[reason] = self.refused.get(reason, 0) + 1

    def counters(self) -> dict[str, int]:
        """Return the counters by their keys in a report (`FLIGHT_COUNTERS`)."""
        return {counter.key: getattr(self, counter.field) for counter in FLIGHT_COUNTERS}


@dataclass(frozen=True)
class FlightCounter:
    """How one of `FlightCounts`' counters is reported."""

    field: str  # its attribute of FlightCounts
    key: str    # its key in an evaluation's report (JSON)
    label: str  # what it counts, in words: in the evaluation's flight line and on /diagnostics


#: The `FlightCounts` counters beside the modes, refusals and drops, in the order reports give
#: them: the one list the evaluation's report and flight line and a node's ``/diagnostics``
#: read.
FLIGHT_COUNTERS = (
    FlightCounter('gated', 'gated', 'fixes gated'),
    FlightCounter('time_jumps', 'time_jumps', 'frame time jumps back'),
    FlightCounter('track_failed', 'track_failed', 'tracked frames failed'),
    FlightCounter('track_lost', 'track_lost', 'tracks lost'),
    FlightCounter('reanchored', 'reanchored_in_background', 're-anchors taken'),
    FlightCounter('reanchor_failed', 'background_reanchor_failed', 're-anchors failed'),
    FlightCounter('reanchor_tracked', 'reanchor_failed_tracked',
                  're-anchors failed, tracked on'),
    FlightCounter('anchors_fused', 'anchors_fused', 'anchors fused with the track'),
)


class FlightLocalizer:
    """Stateful, prior-aided localization over a `Localizer`'s map, camera and stages.

    Parameters
    ----------
    localizer : Localizer
        Its map, frame camera, algorithm, homography and integrity settings are used; its
        stages after matching run every frame.
    config : FlightConfig, optional
    cache_dir : path, optional
        Where the map index is cached (`map_index.MapIndex.build`).

    """

    def __init__(self, localizer: Localizer, config: FlightConfig | None = None,
                 cache_dir: Any = None) -> None:
        self.localizer = localizer
        self.config = config or FlightConfig()
        self._cache_dir = cache_dir
        self.track = TrackPredictor(self.config.motion)
        self.counts = FlightCounts()
        self._initial: Prior | None = None
        self._failures = 0
        self._lost = False
        self._global_matchers: dict[int, DescriptorMatcher] = {}
        self._points = (AnchoredPoints(self.config.tracking) if self.config.tracking is not None
                        else None)
        self._anchor_covariance: FloatArray | None = None  # the anchoring fix's
        #: the frame a background re-anchor detects, as the points tracked it (`_anchor`)
        self._tracked_for_background: FlightResult | None = None
        self._background: BackgroundDetection[tuple[ImageArray, Prior], FlightResult] = (
            BackgroundDetection(_detector_in_process, self._detection_constants()))
        self._last_frame: tuple[float, ImageArray] | None = None  # stamp, frame
        self.index = self._build_index()

    def _build_index(self) -> MapIndex:
        algorithm = self.localizer.algorithm
        camera = self.localizer.frame_camera
        return MapIndex.build(self.localizer.map_view.image, algorithm.name,
                              dict(algorithm.params), camera.width * camera.height,
                              cache_dir=self._cache_dir)

    def set_algorithm(self, name: str, **params: Any) -> None:
        """Switch the algorithm (ValueError leaves the previous one); the index is rebuilt."""
        self.localizer.set_algorithm(name, **params)
        self.index = self._build_index()
        self._global_matchers.clear()
        self.reset()

    def reset(self) -> None:
        """Forget the track (the next frame searches globally unless given a pose)."""
        self.track.reset()
        self._failures = 0
        self._lost = False
        self._background.cancel()
        self._tracked_for_background = None
        if self._points is not None:
            self._points.reset()

    def close(self) -> None:
        """Stop the background re-anchoring process (a localizer that is done with)."""
        self._background.close()

    def _detection_constants(self) -> tuple[Any, ...]:
        """Return what the background re-anchoring process builds its localizer from, once."""
        localizer = self.localizer
        return (localizer.map_view, localizer.frame_camera, localizer.covariance_calibration,
                self._cache_dir)

    def _detection_settings(self) -> tuple[Any, ...]:
        """Return what it builds it from that may change while this one runs (sent each time)."""
        localizer = self.localizer
        return (localizer.algorithm.name, dict(localizer.algorithm.params),
                localizer.matcher_config, localizer.homography_config, localizer.refine,
                localizer.integrity, replace(self.config, tracking=None))

    def set_initial_pose(self, prior: Prior) -> None:
        """Use ``prior`` for the next frame (and forget the track), if it sees the map.

        Raises
        ------
        PriorError
            If the prior's view would not overlap the map; nothing changes then.

        """
        if self._footprint_in_map(prior) is None:
            self.counts.refuse('prior outside the map')
            raise PriorError(f'the pose {prior.describe()} does not see the map')
        self.reset()
        self._initial = prior

    def localize(self, frame: ImageArray, stamp: float, hints: Hints | None = None,
                 prior: Prior | None = None) -> FlightResult:
        """Localize one undistorted frame taken at ``stamp`` (seconds).

        ``prior`` overrides what the localizer would predict (the experiments give each view
        one: views, not a stream, so neither their order nor repeats are checked); ``hints``
        sharpen the prior and steer the global search.
        """
        self.localizer.check_frame_size(frame)
        dropped = None if prior is not None else self._screened(frame, stamp)
        if dropped is not None:
            return dropped
        self._take_background_anchor()
        predicted, used = (None, prior) if prior is not None else self._prior(stamp, hints)
        outcome = None
        if prior is None and used is not None:
            outcome = self._tracked(frame, stamp, used, predicted)
        if outcome is None:
            outcome = self._detected(frame, stamp, hints, used, predicted, prior is None)
        self._account(outcome, stamp)
        return outcome

    def _detected(self, frame: ImageArray, stamp: float, hints: Hints | None,
                  prior: Prior | None, predicted: Prior | None, streamed: bool
                  ) -> FlightResult:
        """Detect the frame, with ``prior`` or globally, and anchor the track on the fix.

        A re-anchor that was only due (`tracking.AnchoredPoints.wants_anchor`, done in order)
        and failed (a blurred or bare frame) does not cost a ``streamed`` frame: its points
        are followed into it after all, the track goes on from its anchor
        (`tracking.AnchoredPoints.settle`, counted), and the frame's times are the
        detection's and the tracking's, stage by stage (`_timed_after`). One that gave a fix
        follows the old points into the frame too, and the new anchor takes the two poses
        fused (`_anchor`); the frame's outcome is the detection's, its times both.
        """
        outcome = (self._with_prior(frame, prior) if prior is not None
                   else self._global(frame, hints))
        self._background.cancel()  # this detection anchors the track now
        points = self._points
        if (streamed and prior is not None and not outcome.localized and points is not None
                and points.wants_anchor and not points.config.background):
            points.settle()
            tracked = self._tracked(frame, stamp, prior, predicted)
            if tracked is not None:
                self.counts.reanchor_tracked += 1
                return _timed_after(outcome.result.timings_ms, tracked)
        tracked = None
        if (streamed and prior is not None and outcome.localized and points is not None
                and points.wants_anchor and not points.config.background):
            timer = StageTimer()
            followed = self._followed(to_gray_uint8(frame), prior, predicted or prior, timer)
            tracked = None if followed is None else followed[0]
            outcome = _timed_after(timer.ms, outcome)
        self._anchor(frame, outcome, tracked)
        return outcome

    def _screened(self, frame: ImageArray, stamp: float) -> FlightResult | None:
        """Drop a frame the stream should not have sent; None to localize it.

        A frame stamped at or before the last one (by at most `OUT_OF_ORDER_S`) is out of
        order; one identical to the last, pixel for pixel, is a stalled camera's repeat
        (a real sensor's noise never repeats): either would be localized where the MAV was,
        not where it is. A stamp further back starts a new time line: the track is dropped.
        """
        last, self._last_frame = self._last_frame, (stamp, frame)
        if last is None:
            return None
        last_stamp, last_frame = last
        check, failure = None, ''
        if last_stamp - OUT_OF_ORDER_S <= stamp <= last_stamp:
            check = 'stamp'
            failure = (f'stamped {stamp:.3f} s, not after the last frame ({last_stamp:.3f} s): '
                       'out of order, dropped')
            self._last_frame = last  # the stream's time goes on from the last in order
        elif stamp < last_stamp:
            self.counts.time_jumps += 1
            self.reset()
        elif last_frame.shape == frame.shape and np.array_equal(last_frame, frame):
            check = 'repeat'
            failure = 'identical to the frame before (a stalled camera?): dropped'
        if check is None:
            return None
        self.counts.dropped[check] = self.counts.dropped.get(check, 0) + 1
        mode = 'global' if self.track.last_pose is None else 'prior'
        return FlightResult(LocalizationResult(0, check=check, failure=failure), mode)

    # ---- tracking -------------------------------------------------------------------------

    def _tracked(self, frame: ImageArray, stamp: float, prior: Prior,
                 predicted: Prior | None = None) -> FlightResult | None:
        """Localize from the last detection's points followed into ``frame``, or None.

        None when there is no track, a re-anchor is due, the frame comes more than
        `TrackingConfig.max_gap_s` after the last fix, the prior predicts a step too large to
        track (`tracking.is_trackable_step`), or the tracked pose fails a check or the gate
        (counted): the frame is then detected. A tracked pose that fails a check of the frame
        itself (`FRAME_FAULTS`: motion blur) is the frame's outcome instead: a detection of
        the same frame fails the same check. The points then go on, and a re-anchor is due
        (`tracking.AnchoredPoints.ask_anchor`). The tracking time is the frame's ``detect``
        stage (it takes the detection's place). The pose's covariance is its own plus the
        anchoring fix's, whose error the tracked points carry.

        The points are warped by ``predicted``, the track's own prediction, when there is
        one, and by ``prior`` otherwise: between two frames the track's rates carry the view
        to within a pixel or two, while an attitude sensor's absolute tilt, which sharpens
        ``prior``, is off by its bias in every frame (1° on the envelope flight: 8.6 px in
        median against 0.6 px with the track's own, `tracking.AnchoredPoints.follow`), and so
        is a rangefinder's height, by its noise. ``prior`` gates the tracked pose.

        A re-anchor that falls due (`tracking.AnchoredPoints.wants_anchor`) detects the frame
        instead; with `TrackingConfig.background`, one that will soon be due
        (`wants_anchor_soon`) starts its detection on a second thread and tracks the frame
        still; the result anchors a later frame (`_take_background_anchor`), and is waited
        for only when the points cannot be followed into the frame, or fail to localize it for
        a fault of theirs (`_track_at_fault`): the frame is then tracked from the new anchor.
        Points that do not follow into a frame with no re-anchor running fail it (check
        ``track``) rather than make it wait for a foreground detection: they are kept for the
        next frame, and a re-anchor is due (it starts in the background then); after
        `TrackingConfig.max_gap_s` without a fix the next frame is detected, as after any gap.
        Not waiting when one is running was tried (SIFT on survey_30hz_shaky, graph at 1×,
        2026-12-24): 836 poses of 900 against 841; the frames of a turn then failed one after
        the other (14 in 0.5 s) until a foreground detection, where the wait had tracked them
        from the new anchor.
        """
        points = self._points
        if points is None or not points.active:
            return None
        last, last_stamp = self.track.last_pose, self.track.last_stamp
        if (last is None or last_stamp is None
                or not 0.0 < stamp - last_stamp <= points.config.max_gap_s
                or not is_trackable_step(last, prior.T_world_cam, points.config)):
            # a gap, or a step too large to follow: detect, and anchor again
            points.reset()
            self._background.cancel()
            return None
        if points.wants_anchor and not points.config.background:
            return None  # a re-anchor due: detect (`_detected` tracks the frame if that fails)
        started = (points.config.background and points.wants_anchor_soon
                   and not self._background.pending)
        if started:
            self._background.start((frame, prior), self._detection_settings())
            self._tracked_for_background = None
        timer = StageTimer()
        gray = to_gray_uint8(frame)
        followed = self._followed(gray, prior, predicted or prior, timer)
        if ((followed is None or _track_at_fault(followed[0])) and self._background.pending
                and self._take_background_anchor(wait=True) and points.active):
            followed = self._followed(gray, prior, predicted or prior, timer)  # new anchor
        if followed is None:
            self.counts.track_lost += 1
            if not points.config.background or not points.active:
                points.reset()
                return None  # the frame is detected
            # a node: the frame fails, the next is followed from the anchor, re-anchored meanwhile
            return FlightResult(LocalizationResult(
                0, timings_ms=timer.ms, check='track',
                failure='the points did not follow into the frame (re-anchoring in the '
                        'background)'), 'track', prior)
        outcome, inlier_mask = followed
        if not outcome.localized:
            self.counts.track_failed += 1
            if not _track_at_fault(outcome):
                points.ask_anchor()  # the points go on; a sharper frame re-anchors them
                return outcome
            points.reset()
            return None
        points.keep_inliers(inlier_mask, outcome.result.spread)
        if started:
            self._tracked_for_background = outcome
        return outcome

    def _followed(self, gray: NDArray[np.uint8], prior: Prior, warp_prior: Prior,
                  timer: StageTimer) -> tuple[FlightResult, NDArray[np.bool_]] | None:
        """Follow the points into ``gray`` and localize (gated); the outcome, the inliers' mask.

        The points are warped to where ``warp_prior`` puts them; ``prior`` gates the pose.
        None when they could not be followed (`tracking.AnchoredPoints.follow`).
        """
        assert self._points is not None
        localizer = self.localizer
        search = (self._search_frame_px(warp_prior), 3.0 * warp_prior.sigma_yaw_deg)
        followed = self._points.follow(gray, self._predicted_homography(warp_prior), *search)
        timer.lap('detect')
        if followed is None:
            return None
        frame_xy, map_xy = followed
        level = self.index.levels[0]
        estimate = estimate_homography(frame_xy, map_xy, localizer.frame_camera.size,
                                       level.size, localizer.homography_config)
        timer.lap('homography')
        counts = {'features_map': len(map_xy), 'features_frame': len(frame_xy)}
        space = MatchSpace.identity(gray, level.image, level.half_image)
        result = localizer.pose_from_match(space, FeatureMatch(frame_xy, map_xy, estimate), counts,
                                           timer, 'flight', self._anchor_covariance)
        return (self._gated(FlightResult(result, 'track', prior, level.index)),
                estimate.inlier_mask)

    def _search_frame_px(self, prior: Prior) -> float:
        """How far the prior's prediction of the frame may be off: 3 σ of position, frame px.

        Small after two close fixes; large when the last two were far apart (a slow
        detection: no velocity is known, `prior.MotionModel.max_gap_s`), which is when the
        tracker measures the shift first (`tracking.AnchoredPoints.follow`).
        """
        return (3.0 * prior.sigma_xy_m / prior.height_m
                * self.localizer.frame_camera.mean_focal_px)

    def _anchor(self, frame: ImageArray, outcome: FlightResult,
                tracked: FlightResult | None = None) -> None:
        """Anchor the track on a fix's inliers.

        The points' map pixels are where the fix's pose puts them, fused with ``tracked``,
        the old points' pose of the same frame, when both are fixes that agree
        (`pose_fusion.fused_pose`): a tracked frame carries its anchor's error, and the old
        anchor's, carried by the points, is independent of the new detection's. The anchor's
        covariance stays the detection's.

        A global search's anchors provisionally (`tracking.AnchoredPoints.anchor`): matched
        without a prior, against a whole level, it is rougher than a windowed detection, so
        a prior-aided detection with the prior it gives re-anchors at once: in order on the
        next frame; in the background while the frames meanwhile are tracked from it (with
        its covariance), rather than dropped while the camera goes on.
        """
        points = self._points
        if points is None:
            return
        result = outcome.result
        frame_xy, inliers = result.matched_frame_xy, result.inlier_mask
        if (not result.localized or frame_xy is None or inliers is None
                or result.T_world_cam is None or result.covariance is None):
            points.reset()
            return
        limit = points.config.max_anchor_sigma_rel_height * float(result.T_world_cam.t[2])
        weak = protection_level(result.covariance.covariance[:3, :3], 1.0) > limit
        T_world_cam = result.T_world_cam
        other = None if tracked is None else tracked.result
        if (other is not None and other.localized and other.T_world_cam is not None
                and other.covariance is not None):
            fusion = fused_pose(T_world_cam, result.covariance.covariance, other.T_world_cam,
                                other.covariance.covariance)
            if fusion.consistent:
                T_world_cam = fusion.T_world_cam
                self.counts.anchors_fused += 1
        points.anchor(to_gray_uint8(frame), frame_xy[inliers], self._homography_at(T_world_cam),
                      provisional=outcome.mode != 'prior' or weak)
        self._anchor_covariance = result.covariance.covariance

    def _take_background_anchor(self, wait: bool = False) -> bool:
        """Anchor on the background detection if it is done (or once done, with ``wait``).

        Return whether it anchored.

        Its frame is older than the next one tracked: the anchor is warped to each frame by
        the prior's prediction, so that does not matter. A detection the gate refused
        disagrees with the track it was predicted from: neither is trusted, the points are
        dropped and the next frame is detected. One that failed otherwise (the frame held
        too little) leaves the track as it is, to be re-anchored on a later frame.
        """
        try:
            done = self._background.poll(wait)
        except DetectionProcessError:
            self.counts.reanchor_failed += 1  # the next re-anchor starts another process
            return False
        if done is None or self._points is None:
            return False
        (frame, _), outcome = done
        tracked, self._tracked_for_background = self._tracked_for_background, None
        if outcome.localized:
            self.counts.reanchored += 1
            self._anchor(frame, outcome, tracked)
            return True
        self.counts.reanchor_failed += 1
        if outcome.result.check == 'gate':
            self.counts.gated += 1
            self._points.reset()
        return False

    def _account(self, outcome: FlightResult, stamp: float) -> None:
        self.counts.modes[outcome.mode] += 1
        if outcome.result.check == 'gate':
            self.counts.gated += 1
        result = outcome.result
        if result.localized:
            assert result.T_world_cam is not None and result.covariance is not None
            self.track.update(stamp, result.T_world_cam, result.covariance.covariance)
            self._failures = 0
            self._lost = False
        elif outcome.mode == 'prior':
            self._failures += 1
            if self._failures >= self.config.lost_after:
                self.track.reset()
                self._lost = True

    def _prior(self, stamp: float, hints: Hints | None) -> tuple[Prior | None, Prior | None]:
        """Return the frame's priors: the track's own (None: no velocity known), and the used.

        The one used is sharpened by ``hints`` (`Prior.with_attitude`, `Prior.with_height`);
        the track's own is what tracked points are warped by (`_followed`).
        """
        prior = self.track.predict(stamp)
        predicted = prior if prior is not None and self.track.knows_velocity else None
        if prior is None and self._initial is not None:
            prior, self._initial = self._initial, None
        elif prior is None and self.track.last_stamp is not None:
            self.track.reset()  # the last fix is too old to predict from
            self._lost = True
        if prior is None:
            return None, None
        if hints is not None:
            prior = self._sharpened(prior, hints)
        return predicted, prior

    def _sharpened(self, prior: Prior, hints: Hints) -> Prior:
        try:
            if hints.R_world_cam is not None:
                prior = prior.with_attitude(hints.R_world_cam, hints.sigma_tilt_deg)
            if hints.height_m is not None:
                prior = prior.with_height(hints.height_m, hints.sigma_height_m)
        except PriorError:
            self.counts.refuse('hint makes the prior unusable')
        return prior

    # ---- prior-aided matching -------------------------------------------------------------

    def _footprint_in_map(self, prior: Prior) -> tuple[FloatArray, bool] | None:
        """Return the prior's predicted outline of the frame's used part in map pixels.

        None if it does not overlap the map; else the outline and whether the used part was
        clipped. The used part is the frame itself, or for a camera tilted so far that its far
        edge nears the horizon, the part whose ground is sampled at most
        `MAX_OBLIQUE_STRETCH` times coarser than at the frame's centre (`ground_facing_part`).
        """
        H = self._predicted_homography(prior)
        corners = frame_corners(*self.localizer.frame_camera.size)
        polygon = ground_facing_part(corners, H)
        if polygon is None:
            return None
        outline = apply_homography(H, polygon)
        map_w, map_h = self.localizer.map_view.camera.size
        (x0, y0), (x1, y1) = outline.min(axis=0), outline.max(axis=0)
        if x1 < 0 or y1 < 0 or x0 > map_w - 1 or y0 > map_h - 1:
            return None
        return outline, polygon is not corners

    def _predicted_homography(self, prior: Prior) -> FloatArray:
        """Frame pixels → map pixels, if the camera were where the prior says."""
        return self._homography_at(prior.T_world_cam)

    def _homography_at(self, T_world_cam: RigidTransform) -> FloatArray:
        """Frame pixels → map pixels for the frame camera at ``T_world_cam``."""
        return self.localizer.map_view.homography_from(T_world_cam,
                                                       self.localizer.frame_camera.K)

    def _margin_map_px(self, prior: Prior) -> float:
        """Return the window's margin: ``window_sigmas`` of the prior's uncertainty, map px."""
        camera = self.localizer.frame_camera
        half_fov = math.atan(math.hypot(camera.width, camera.height) / 2
                             / camera.mean_focal_px)
        reach = prior.height_m * math.tan(min(half_fov + math.radians(prior.tilt_deg), 1.4))
        sigma_m = math.sqrt(prior.sigma_xy_m ** 2 + (reach * math.radians(prior.sigma_yaw_deg))
                            ** 2 + (reach * prior.sigma_z_m / prior.height_m) ** 2
                            + (prior.height_m * math.radians(prior.sigma_tilt_deg)) ** 2)
        return self.config.window_sigmas * sigma_m / self.localizer.map_view.gsd_m

    def _with_prior(self, frame: ImageArray, prior: Prior) -> FlightResult:
        localizer = self.localizer
        timer = StageTimer()
        mode = 'prior'
        footprint = self._footprint_in_map(prior)
        if footprint is None:
            self.counts.refuse('prior outside the map')
            return FlightResult(LocalizationResult(0, timings_ms=timer.ms, check='prior',
                                                   failure="the prior's view does not see the "
                                                           'map'), mode, prior)
        outline, clipped = footprint
        scale = localizer.map_view.scale_change(prior.T_world_cam, localizer.frame_camera.K)
        level = self.index.level_for(scale)
        view_gsd = max(1.0, scale)  # map pixels per view pixel: never finer than the map
        to_view = level_scale_matrix(view_gsd) @ self._predicted_homography(prior)
        margin = self._margin_map_px(prior)
        map_w, map_h = localizer.map_view.camera.size
        # the window: the predicted footprint grown by the margin, within the map
        low = np.maximum(outline.min(axis=0) - margin, [0.0, 0.0])
        high = np.minimum(outline.max(axis=0) + margin, [map_w - 1.0, map_h - 1.0])
        # the view: the warped frame, where it can meet the window
        to_level_gsd = level_scale_matrix(view_gsd)
        frame_in_view = apply_homography(to_level_gsd, outline)
        window_in_view = apply_homography(to_level_gsd, np.array([low, high]))
        x0, y0 = np.floor(np.maximum(frame_in_view.min(axis=0) - VIEW_PAD,
                                     window_in_view[0])).astype(int)
        x1, y1 = np.ceil(np.minimum(frame_in_view.max(axis=0) + VIEW_PAD,
                                    window_in_view[1])).astype(int)
        camera = localizer.frame_camera
        if (x1 - x0 + 1) * (y1 - y0 + 1) > MAX_VIEW_AREA_FRAMES * camera.width * camera.height:
            return FlightResult(LocalizationResult(0, timings_ms=timer.ms, check='prior',
                                                   failure="the prior's view of the map is "
                                                           'too large (far from nadir?)'),
                                mode, prior, level.index)
        crop = np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]])
        to_view = crop @ to_view
        view = _warped(to_gray_uint8(frame), to_view, (x1 - x0 + 1, y1 - y0 + 1),
                       apply_homography(crop @ to_level_gsd, outline) if clipped else None)
        from_map = level.from_map
        low_level, high_level = apply_homography(from_map, np.array([low, high]))
        window = level.features_in(*low_level, *high_level)
        min_inliers = localizer.homography_config.min_inliers
        if len(window) < min_inliers:
            return FlightResult(LocalizationResult(len(window), timings_ms=timer.ms,
                                                   check='window',
                                                   failure=f"the prior's window holds "
                                                           f'{len(window)} map features'),
                                mode, prior, level.index)
        bounds = np.concatenate([np.floor(low_level), np.ceil(high_level)])
        magnify = self._magnification(view, level, bounds.astype(int))
        algorithm = localizer.algorithm
        features = magnified_features(algorithm, view, magnify)
        if magnify > 1:  # the window's map, magnified as the view is
            x0, y0, x1, y1 = bounds.astype(int)
            magnified = magnified_features(algorithm, level.image[y0:y1 + 1, x0:x1 + 1],
                                           magnify, (x0, y0))
            window_xy, window_descriptors = magnified.points_xy, magnified.descriptors
        else:
            limit = min(MAX_WINDOW_FEATURES, WINDOW_FEATURES_PER_VIEW_FEATURE * len(features))
            kept = _strongest(level, window, limit)
            # rows of the level's arrays: no keypoint objects (8 000 of them took 1.2 ms)
            window_xy, window_descriptors = level.points_xy[kept], level.features.descriptors[kept]
        timer.lap('detect')
        space = MatchSpace(to_gray_uint8(frame), (view.shape[1], view.shape[0]), level.image,
                           level.half_image, _inverse(to_view), _inverse(from_map))
        matcher = DescriptorMatcher(localizer.algorithm.norm, localizer.matcher_config)
        matcher.set_map(window_descriptors)
        # guided: a view feature's candidates lie within the margin of where the prior puts it
        level_from_view = from_map @ _inverse(crop @ to_level_gsd)
        guide = (level_from_view, max(margin / level.factor, MIN_GUIDE_RADIUS))
        found = self._match(features, window_xy, level, space, timer, matcher, guide)
        outcome = self._solved(features, len(window), found, space, timer, mode, level, prior)
        return self._gated(outcome)

    def _magnification(self, view: NDArray[np.uint8], level: MapLevel,
                       window: NDArray[np.int64]) -> int:
        """Return how many times to magnify the view and its window (1: not at all).

        `SMALL_VIEW_MAGNIFICATION` for a small view of a frame finer than the map: fewer pixels
        than `SMALL_VIEW_SHARE` of the frame's, and a window (level pixels
        ``x0, y0, x1, y1``) that magnified holds at most `MAX_VIEW_AREA_FRAMES` frames' pixels.
        """
        camera = self.localizer.frame_camera
        pixels = camera.width * camera.height
        if level.index != 0 or view.size >= SMALL_VIEW_SHARE * pixels:
            return 1
        x0, y0, x1, y1 = window
        magnified = (x1 - x0 + 1) * (y1 - y0 + 1) * SMALL_VIEW_MAGNIFICATION ** 2
        return SMALL_VIEW_MAGNIFICATION if magnified <= MAX_VIEW_AREA_FRAMES * pixels else 1

    def _gated(self, outcome: FlightResult) -> FlightResult:
        result, prior = outcome.result, outcome.prior
        if not result.localized or prior is None:
            return outcome
        assert result.T_world_cam is not None and result.covariance is not None
        distance = innovation(prior, result.T_world_cam, result.covariance.covariance)
        if distance <= self.config.gate_chi2:
            return replace(outcome, innovation=distance)
        failed = replace(result, T_world_cam=None, T_map_cam=None, covariance=None,
                         check='gate', failure=f'the fix is {math.sqrt(distance):.1f} σ from '
                                               f'the prior (gate '
                                               f'{math.sqrt(self.config.gate_chi2):.1f} σ)')
        return replace(outcome, result=failed, innovation=distance)

    # ---- global search --------------------------------------------------------------------

    def _global(self, frame: ImageArray, hints: Hints | None) -> FlightResult:
        """Match the frame against whole pyramid levels; the best candidate that passes.

        An algorithm that is not rotation invariant (upright SURF) is given the frame turned
        in steps of `GLOBAL_TURN_STEP_DEG` as well, as GisNav turns its map to the heading:
        without a prior nothing says how the frame is turned from the map. The first
        candidate localized with `GLOBAL_ENOUGH_INLIERS` ends the search.
        """
        mode = 'lost' if self._lost else 'global'
        best: FlightResult | None = None
        timer = StageTimer()  # the whole search: every candidate's stages add up
        for outcome in self._global_candidates(to_gray_uint8(frame), self._global_scales(hints),
                                               mode, timer):
            if best is None or _better(outcome, best):
                best = outcome
            if best.localized and best.result.inliers >= GLOBAL_ENOUGH_INLIERS:
                break  # the candidates not yet made are never computed
        assert best is not None
        return replace(best, result=replace(best.result, timings_ms=dict(timer.ms)))

    def _global_candidates(self, gray: NDArray[np.uint8], scales: list[float], mode: str,
                           timer: StageTimer) -> Iterator[FlightResult]:
        """Yield the global search's candidates, one per turn and scale, as they are made."""
        localizer = self.localizer
        turns = ((0.0,) if localizer.algorithm.rotation_invariant
                 else tuple(np.arange(0.0, 360.0, GLOBAL_TURN_STEP_DEG)))
        for turn in turns:
            turned, view_from_frame = _turned(gray, float(turn))
            native: Features | None = None
            for scale in scales:
                if scale < 1.0:
                    view = shrink(turned, 1.0 / scale)
                    features = localizer.algorithm.detect_and_compute(view)
                    to_view = level_scale_matrix(1.0 / scale) @ view_from_frame
                else:
                    view, to_view = turned, view_from_frame
                    native = native or localizer.algorithm.detect_and_compute(turned)
                    features = native
                timer.lap('detect')
                level = self.index.level_for(scale)
                space = MatchSpace(gray, (view.shape[1], view.shape[0]), level.image,
                                   level.half_image, _inverse(to_view),
                                   _inverse(level.from_map))
                found = self._match(features, level.points_xy, level, space, timer,
                                    self._global_matcher(level))
                yield self._solved(features, len(level.features), found, space, timer, mode,
                                   level, None)

    def prepare_global_search(self, hints: Hints | None = None) -> None:
        """Build the matchers of the levels a global search with ``hints`` would search.

        Else the first global search builds them (FLANN's index of a level: 0.2 s for SIFT).
        """
        for scale in self._global_scales(hints):
            self._global_matcher(self.index.level_for(scale))

    def prepare_reanchoring(self) -> None:
        """Start the background re-anchoring process and have it build its localizer.

        Without waiting for either: else the first re-anchor started the process, and the
        frame that asked for it waited 0.4 s (idle; the fork server's start and imports, a
        dozen frames of a 30 Hz camera), and the re-anchor for the process's map index. No
        effect without `TrackingConfig.background`.
        """
        tracking = self.config.tracking
        if tracking is not None and tracking.background:
            self._background.prepare(self._detection_settings())

    def _global_scales(self, hints: Hints | None) -> list[float]:
        if hints is None or hints.height_m is None or not hints.height_m > 0:
            return list(self.config.global_scales)
        tilt = 0.0
        if hints.R_world_cam is not None:
            tilt = math.acos(float(np.clip(-hints.R_world_cam[2, 2], -1.0, 1.0)))
        frame_gsd = (hints.height_m / max(math.cos(tilt), 0.2)
                     / self.localizer.frame_camera.mean_focal_px)
        return [frame_gsd / self.localizer.map_view.gsd_m]

    def _global_matcher(self, level: MapLevel) -> DescriptorMatcher:
        matcher = self._global_matchers.get(level.index)
        if matcher is None:
            config = self.localizer.matcher_config
            if len(level.features) > FLANN_ABOVE:
                config = MatcherConfig(config.ratio, config.mutual, 'flann')
            matcher = DescriptorMatcher(self.localizer.algorithm.norm, config)
            matcher.set_map(level.features.descriptors)
            self._global_matchers[level.index] = matcher
        return matcher

    # ---- shared ---------------------------------------------------------------------------

    def _match(self, features: Features, map_xy: FloatArray, level: MapLevel,
               space: MatchSpace, timer: StageTimer, matcher: DescriptorMatcher,
               guide: tuple[FloatArray, float] | None = None) -> FeatureMatch:
        """Match and fit the homography.

        ``matcher`` holds the map features' descriptors, ``map_xy`` their level pixels (row
        for row). ``guide`` (view → level, a radius in level pixels) restricts each feature's
        candidates to those near where it predicts it (`DescriptorMatcher.match_near`).
        """
        features_xy = features.points_xy
        if guide is None:
            matches = matcher.match(features.descriptors)
        else:
            level_from_view, radius = guide
            matches = matcher.match_near(features.descriptors,
                                         apply_homography(level_from_view, features_xy),
                                         map_xy, radius)
        timer.lap('match')
        view_xy = features_xy[matches.frame_idx]
        level_xy = map_xy[matches.map_idx]
        estimate = estimate_homography(view_xy, level_xy, space.view_size, level.size,
                                       self.localizer.homography_config)
        timer.lap('homography')
        return FeatureMatch(view_xy, level_xy, estimate)

    def _solved(self, features: Features, map_count: int, found: FeatureMatch,
                space: MatchSpace, timer: StageTimer, mode: str, level: MapLevel,
                prior: Prior | None) -> FlightResult:
        counts: dict[str, Any] = {'features_map': map_count, 'features_frame': len(features)}
        if len(features) == 0:
            return FlightResult(LocalizationResult(**counts, timings_ms=timer.ms,
                                                   check='features',
                                                   failure='no features in the frame (no '
                                                           'texture?)'),
                                mode, prior, level.index)
        result = self.localizer.pose_from_match(space, found, counts, timer, 'flight')
        return FlightResult(result, mode, prior, level.index)


def _track_at_fault(outcome: FlightResult) -> bool:
    """Whether a tracked frame failed for its points (not `FRAME_FAULTS`): an anchor helps."""
    return not outcome.localized and outcome.result.check not in FRAME_FAULTS


def _timed_after(first_ms: dict[str, float], then: FlightResult) -> FlightResult:
    """Return ``then`` with the stage times ``first_ms`` of other work added stage by stage."""
    timings = dict(then.result.timings_ms)
    for stage, ms in first_ms.items():
        timings[stage] = timings.get(stage, 0.0) + ms
    return replace(then, result=replace(then.result, timings_ms=timings))


def _better(candidate: FlightResult, best: FlightResult) -> bool:
    """Whether ``candidate`` beats ``best``: a fix beats a failure, then more inliers win."""
    if candidate.localized != best.localized:
        return candidate.localized
    return candidate.result.inliers > best.result.inliers


def _turned(gray: NDArray[np.uint8], degrees: float) -> tuple[NDArray[np.uint8], FloatArray]:
    """Return the frame turned by ``degrees`` about its centre, whole, and frame → turned.

    Unturned, the frame itself; turned, on a canvas as wide as the frame's diagonal.
    """
    if degrees == 0.0:
        return gray, np.eye(3)
    height, width = gray.shape
    side = int(math.ceil(math.hypot(width, height)))
    turn = np.vstack([cv2.getRotationMatrix2D(((width - 1) / 2, (height - 1) / 2), degrees,
                                              1.0), [0.0, 0.0, 1.0]])
    turn[:2, 2] += (side - width) / 2, (side - height) / 2
    image = cv2.warpAffine(gray, turn[:2], (side, side), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return np.asarray(image, np.uint8), np.asarray(turn, np.float64)


def magnified_features(algorithm: FeatureAlgorithm, image: NDArray[np.uint8], magnify: int,
                       origin: tuple[int, int] = (0, 0)) -> Features:
    """Detect and describe ``image`` magnified ``magnify`` times; keypoints in its pixels.

    Keypoint positions are given in ``image``'s pixels plus ``origin`` (pixel centres), their
    sizes in its pixels. Magnifying invents no detail when both images compared are magnified
    alike: it lets the detector's finest scale and the descriptor's patch (ORB's is 31 px)
    reach features a few map pixels across, as Lowe (2004) doubles the input image.
    """
    if magnify == 1:
        return algorithm.detect_and_compute(image)
    big = cv2.resize(image, (image.shape[1] * magnify, image.shape[0] * magnify),
                     interpolation=cv2.INTER_LINEAR)
    found = algorithm.detect_and_compute(big)
    ox, oy = origin
    keypoints = tuple(cv2.KeyPoint((kp.pt[0] + 0.5) / magnify - 0.5 + ox,
                                   (kp.pt[1] + 0.5) / magnify - 0.5 + oy, kp.size / magnify,
                                   kp.angle, kp.response, kp.octave, kp.class_id)
                      for kp in found.keypoints)
    return Features(keypoints, found.descriptors)


def _detector_in_process(constants: tuple[Any, ...], settings: tuple[Any, ...]
                         ) -> Callable[[tuple[ImageArray, Prior]], FlightResult]:
    """Build the background re-anchoring process's detector (`FlightLocalizer._with_prior`).

    From `FlightLocalizer._detection_constants` and `_detection_settings`: the same map,
    camera, algorithm and settings, its own map index (read from the cache the localizer
    wrote, unless caching is off).
    """
    map_view, frame_camera, calibration, cache_dir = constants
    name, params, matcher, homography, refine, integrity, config = settings
    flight = FlightLocalizer(Localizer(map_view, frame_camera, name, params, matcher,
                                       homography, refine, integrity, calibration),
                             config, cache_dir)

    def detect(item: tuple[ImageArray, Prior]) -> FlightResult:
        frame, prior = item
        return flight._with_prior(frame, prior)

    return detect


def _inverse(H: FloatArray) -> FloatArray:
    return np.asarray(np.linalg.inv(H), np.float64)


def _strongest(level: MapLevel, rows: NDArray[np.int64], limit: int) -> NDArray[np.int64]:
    """Keep about ``limit`` of ``rows`` (all if fewer): the strongest of each index cell.

    Every cell keeps the same share of its features, the strongest by response, so the kept
    ones cover the window as all of them did (a high-contrast part of the map does not crowd
    out the rest, and the inliers' spread is not cut).
    """
    if len(rows) <= limit:
        return rows
    xy = level.points_xy[rows]
    cell = ((xy[:, 1] // CELL_SIDE).astype(np.int64) * level.columns
            + (xy[:, 0] // CELL_SIDE).astype(np.int64))
    order = np.lexsort((-level.responses[rows], cell))  # by cell, strongest first
    _, start, count = np.unique(cell[order], return_index=True, return_counts=True)
    rank = np.arange(len(order)) - np.repeat(start, count)
    quota = np.repeat(np.ceil(count * (limit / len(rows))), count)
    return np.sort(rows[order[rank < quota]])


def ground_facing_part(corners: FloatArray, H: FloatArray) -> FloatArray | None:
    """Clip the frame's outline ``corners`` to where ``H`` samples the ground finely enough.

    A homography's local linear stretch at a pixel grows as ``w^(-3/2)`` with its projective
    depth ``w`` (the third coordinate of ``H·p``); the pixels kept are those with ``w`` at
    least ``MAX_OBLIQUE_STRETCH^(-2/3)`` times the centre's (a half-plane in the frame: the
    clipped outline stays convex). ``H`` is known up to scale, sign included: the centre, which
    a camera tilted less than 90° always sees on the ground, fixes the sign. None for a
    degenerate ``H``.
    """
    centre = corners.mean(axis=0)
    depth = np.asarray(H, np.float64)[2]
    w_centre = float(depth @ [centre[0], centre[1], 1.0])
    if not np.isfinite(w_centre) or w_centre == 0:
        return None
    if w_centre < 0:
        depth, w_centre = -depth, -w_centre
    w_min = w_centre * MAX_OBLIQUE_STRETCH ** (-2.0 / 3.0)
    w = np.column_stack([corners, np.ones(len(corners))]) @ depth
    if np.all(w >= w_min):
        return corners
    return clipped_to_half_plane(corners, depth - [0.0, 0.0, w_min])


def _warped(gray: NDArray[np.uint8], to_view: FloatArray, size: tuple[int, int],
            used: FloatArray | None = None) -> NDArray[np.uint8]:
    """Warp the frame into the view, low-pass filtered first where the warp shrinks it.

    The shrink factor is the warp's at the frame centre (frame pixels per view pixel); a
    Gaussian of σ = 0.6·√(d² − 1) frame pixels takes out what the view cannot hold. Given
    ``used`` (view pixels: the frame's ground-facing part), only that polygon is kept.
    """
    centre = np.array([(gray.shape[1] - 1) / 2, (gray.shape[0] - 1) / 2])
    step = apply_homography(to_view, np.array([centre, centre + [1.0, 0.0],
                                               centre + [0.0, 1.0]]))
    jacobian = np.column_stack([step[1] - step[0], step[2] - step[0]])
    shrink = 1.0 / math.sqrt(max(abs(float(np.linalg.det(jacobian))), 1e-12))
    source = gray
    if shrink > 1.05:
        sigma = 0.6 * math.sqrt(shrink ** 2 - 1)
        source = np.asarray(cv2.GaussianBlur(gray, (0, 0), sigma), np.uint8)
    view = np.asarray(cv2.warpPerspective(source, to_view, size, flags=cv2.INTER_LINEAR,
                                          borderMode=cv2.BORDER_CONSTANT, borderValue=0),
                      np.uint8)
    if used is not None:
        mask = np.zeros(view.shape, np.uint8)
        cv2.fillConvexPoly(mask, np.round(used).astype(np.int32), 255)
        view[mask == 0] = 0
    return view
