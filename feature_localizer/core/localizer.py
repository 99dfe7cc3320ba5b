"""The pipeline the nodes and the command line share: frame + map -> metric camera pose.

`Localizer` owns the map (image, camera, pose and its features for the current algorithm) and
turns each undistorted frame into a `LocalizationResult`: per-stage counts and timings, the
homography, the chosen decomposition, the camera pose in the world frame and the footprint, or
a failure with its reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.covariance_calibration import (
    AlgorithmCalibration,
    CovarianceCalibration,
    packaged_covariance_calibration,
)
from feature_localizer.core.decomposition import (
    choose,
    decompose,
    DecompositionChoice,
    normalised_homography,
)
from feature_localizer.core.features import (
    create_feature_algorithm,
    FeatureAlgorithm,
    Features,
    to_gray_uint8,
)
from feature_localizer.core.footprint import apply_homography, five_points
from feature_localizer.core.homography import (
    estimate_homography,
    HomographyConfig,
    HomographyEstimate,
)
from feature_localizer.core.image_array import ImageArray
from feature_localizer.core.integrity import (
    blur_ratio,
    check_pose,
    halved,
    inlier_spread,
    inlier_view_deg,
    IntegrityConfig,
    IntegrityFailure,
    PoseEvidence,
    rival_placement,
)
from feature_localizer.core.map_view import MapView
from feature_localizer.core.matching import DescriptorMatcher, MatcherConfig
from feature_localizer.core.pose_refinement import (
    ground_points,
    pose_covariance,
    PoseCovariance,
    refine_on_plane,
)
from feature_localizer.core.rigid_transform import FloatArray, RigidTransform

#: Pipeline stages, in order, as keys of `LocalizationResult.timings_ms`.
STAGES = ('detect', 'match', 'homography', 'decompose', 'refine', 'total')
#: What `LocalizationResult.check` names when a frame fails before the integrity checks
#: (`integrity.CHECKS` name the others): no features, no acceptable homography, no
#: physically possible decomposition.
STAGE_CHECKS = ('features', 'homography', 'decomposition')


@dataclass(frozen=True)
class LocalizationResult:
    """Everything one frame gave.

    Attributes
    ----------
    features_map, features_frame : int
        Keypoints of the map (for the current algorithm) and of the frame.
    matches_ratio : int
        Matches that passed the ratio test (and the mutual check, if on).
    inliers : int
        Matches supporting the homography.
    H : ndarray, shape (3, 3), or None
        Frame pixels -> map pixels.
    decomposition : DecompositionChoice or None
    T_world_cam : RigidTransform or None
        The frame camera's pose in the world frame (refined on the ground plane if the
        Localizer refines, else the decomposition's).
    T_map_cam : RigidTransform or None
        The same pose in the map camera frame.
    footprint_xy : ndarray, shape (5, 2), or None
        The thesis's five points (centre, square) projected into the map image.
    covariance : PoseCovariance or None
        Uncertainty of ``T_world_cam`` (`pose_refinement.pose_covariance`).
    timings_ms : dict
        Milliseconds per stage of `STAGES` that ran.
    failure : str or None
        Why the frame was not localized.
    check : str or None
        The check that failed it (one of `STAGE_CHECKS` or `integrity.CHECKS`, or ``decode``
        where a driver could not decode the frame); None when localized.
    spread : float or None
        `integrity.inlier_spread` of the inliers, once there was a pose to check.

    """

    features_map: int
    features_frame: int = 0
    matches_ratio: int = 0
    inliers: int = 0
    H: FloatArray | None = None
    decomposition: DecompositionChoice | None = None
    T_world_cam: RigidTransform | None = None
    T_map_cam: RigidTransform | None = None
    footprint_xy: FloatArray | None = None
    covariance: PoseCovariance | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    failure: str | None = None
    check: str | None = None
    spread: float | None = None
    matched_frame_xy: FloatArray | None = field(default=None, repr=False)
    matched_map_xy: FloatArray | None = field(default=None, repr=False)
    inlier_mask: NDArray[np.bool_] | None = field(default=None, repr=False)

    @property
    def localized(self) -> bool:
        """Whether a metric pose was found."""
        return self.T_world_cam is not None

    @property
    def inlier_ratio(self) -> float:
        """Inliers over ratio-test matches (0 without matches)."""
        return self.inliers / self.matches_ratio if self.matches_ratio else 0.0


class StageTimer:
    """Milliseconds of each pipeline stage (`STAGES`) and ``total`` since the timer was made."""

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}
        self._start = self._clock = time.perf_counter()

    def lap(self, stage: str) -> None:
        """End ``stage`` now: its time since the last lap, and the total so far.

        A stage lapped again adds up (a global search's candidates).
        """
        now = time.perf_counter()
        self.ms[stage] = self.ms.get(stage, 0.0) + (now - self._clock) * 1e3
        self.ms['total'] = (now - self._start) * 1e3
        self._clock = now


@dataclass(frozen=True)
class FeatureMatch:
    """A frame's features matched to a map's, and the homography frame → map they give."""

    #: Ratio-test matches: frame pixels and the map pixels they matched.
    frame_xy: FloatArray
    map_xy: FloatArray
    estimate: HomographyEstimate


@dataclass(frozen=True)
class MatchSpace:
    """Where a frame's features were matched, and how those pixels relate to frame and map.

    Frame mode matches the frame itself against the whole map (`MatchSpace.identity`); flight
    mode matches a normalized view of the frame against one level of the map pyramid.
    """

    #: The frame (undistorted, grayscale uint8), as it came.
    frame_gray: NDArray[np.uint8]
    #: (width, height) of the image the matcher detected the frame's features in.
    view_size: tuple[int, int]
    #: The map image the matcher's map pixels belong to (the map, or a level of it).
    map_image: NDArray[np.uint8]
    #: That image `integrity.halved`, for the blur check (halved once per map image).
    map_half: NDArray[np.uint8]
    #: Homography from the matcher's frame pixels to the frame's pixels.
    frame_from_view: FloatArray
    #: Homography from the matcher's map pixels to the map's pixels.
    map_from_level: FloatArray

    @classmethod
    def identity(cls, frame: ImageArray, map_gray: NDArray[np.uint8],
                 map_half: NDArray[np.uint8]) -> MatchSpace:
        """Frame against map (and the map halved), pixels as they are."""
        gray = to_gray_uint8(frame)
        return cls(gray, (gray.shape[1], gray.shape[0]), map_gray, map_half, np.eye(3),
                   np.eye(3))

    def to_frame_map(self, H_view_level: FloatArray) -> FloatArray:
        """Turn a homography view → level into frame → map (normalized to ``H[2, 2] = 1``)."""
        H: FloatArray = self.map_from_level @ H_view_level @ np.linalg.inv(self.frame_from_view)
        return np.asarray(H / H[2, 2], np.float64)

    def frame_to_level(self, H_frame_map: FloatArray) -> FloatArray:
        """Turn a homography frame → map into frame → the matcher's map pixels."""
        return np.linalg.inv(self.map_from_level) @ H_frame_map


def match_and_fit(features: Features, map_features: Features, matcher: DescriptorMatcher,
                  frame_size: tuple[int, int], map_size: tuple[int, int],
                  config: HomographyConfig, timer: StageTimer) -> FeatureMatch:
    """Match (``matcher`` holds the map's descriptors) and fit the homography, timed.

    The ``match`` and ``homography`` stages of the pipeline, which `Localizer.localize` and
    ``feature-localizer match`` share.
    """
    matches = matcher.match(features.descriptors)
    timer.lap('match')
    frame_xy = features.points_xy[matches.frame_idx]
    map_xy = map_features.points_xy[matches.map_idx]
    estimate = estimate_homography(frame_xy, map_xy, frame_size, map_size, config)
    timer.lap('homography')
    return FeatureMatch(frame_xy, map_xy, estimate)


class Localizer:
    """Localizes undistorted frames of one camera against one map.

    Parameters
    ----------
    map_view : MapView
    frame_camera : CameraModel
        Undistorted pinhole model of the frames.
    algorithm : str
        A name of `feature_localizer.core.features.known_algorithms`.
    algorithm_params : dict, optional
        Overrides of the algorithm's parameters.
    matcher : MatcherConfig, optional
    homography : HomographyConfig, optional
    refine : bool
        Refine the decomposed pose on the known ground plane (`pose_refinement`).
    integrity : IntegrityConfig, optional
        The checks a pose must pass to be reported (`integrity`; default: on).
    covariance_calibration : CovarianceCalibration, optional
        Variance factors of the pose covariance per algorithm (`covariance_calibration`;
        default: the packaged calibration; ``CovarianceCalibration()`` for the raw one).

    """

    def __init__(self, map_view: MapView, frame_camera: CameraModel, algorithm: str = 'SIFT',
                 algorithm_params: dict[str, Any] | None = None,
                 matcher: MatcherConfig | None = None,
                 homography: HomographyConfig | None = None, refine: bool = True,
                 integrity: IntegrityConfig | None = None,
                 covariance_calibration: CovarianceCalibration | None = None) -> None:
        if frame_camera.is_distorted:
            raise ValueError('the Localizer takes undistorted frames: give it the pinhole '
                             'model of the undistorted images')
        self.map_view = map_view
        self.frame_camera = frame_camera
        self.matcher_config = matcher or MatcherConfig()
        self.homography_config = homography or HomographyConfig()
        self.refine = refine
        self.integrity = integrity or IntegrityConfig()
        self._map_gray = to_gray_uint8(map_view.image)
        self._map_half = halved(self._map_gray)
        self.covariance_calibration = (packaged_covariance_calibration()
                                       if covariance_calibration is None
                                       else covariance_calibration)
        self._previous_R: FloatArray | None = None
        self._map_features: Features | None = None
        self._matcher: DescriptorMatcher | None = None
        self.set_algorithm(algorithm, **(algorithm_params or {}))

    @property
    def algorithm(self) -> FeatureAlgorithm:
        """The feature algorithm in use."""
        return self._algorithm

    @property
    def map_features(self) -> Features:
        """The whole map's features for the current algorithm.

        Computed once, when first needed: flight mode, which matches against
        `map_index.MapIndex` levels, never pays for a whole-map detection.
        """
        if self._map_features is None:
            features = self._algorithm.detect_and_compute(self.map_view.image)
            matcher = DescriptorMatcher(self._algorithm.norm, self.matcher_config)
            matcher.set_map(features.descriptors)
            self._map_features, self._matcher = features, matcher
        return self._map_features

    @property
    def map_gray(self) -> NDArray[np.uint8]:
        """The map image in grayscale."""
        return self._map_gray

    def calibration_fit(self, mode: str = 'frame') -> AlgorithmCalibration:
        """Return the covariance calibration of the current algorithm in ``mode``."""
        return self.covariance_calibration.of(self._algorithm.name, mode)

    def set_algorithm(self, name: str, **params: Any) -> None:
        """Switch the feature algorithm; the map's features are computed again, once.

        Raises
        ------
        ValueError
            For an unknown algorithm or parameter; the previous algorithm stays in use.

        """
        algorithm = create_feature_algorithm(name, **params)
        self._algorithm = algorithm
        self._map_features = None
        self._matcher = None
        self._previous_R = None

    def check_frame_size(self, frame: ImageArray) -> None:
        """Raise ValueError unless ``frame`` has the frame camera's size."""
        height, width = frame.shape[:2]
        if (width, height) != self.frame_camera.size:
            raise ValueError(f'frame is {width}×{height}, the camera model is '
                             f'{self.frame_camera.width}×{self.frame_camera.height}')

    def localize(self, frame: ImageArray) -> LocalizationResult:
        """Localize one undistorted frame (grayscale or BGR, of the frame camera's size).

        Raises
        ------
        ValueError
            If the frame's size is not the frame camera's. Everything else that goes wrong
            (no texture, too few matches, a degenerate homography, ...) is a failed result.

        """
        self.check_frame_size(frame)
        map_features = self.map_features
        assert self._matcher is not None
        timer = StageTimer()
        timings = timer.ms
        counts: dict[str, Any] = {'features_map': len(map_features)}
        features = self._algorithm.detect_and_compute(frame)
        timer.lap('detect')
        counts['features_frame'] = len(features)
        if len(features) == 0:
            return LocalizationResult(**counts, timings_ms=timings, check='features',
                                      failure='no features in the frame (no texture?)')
        found = match_and_fit(features, map_features, self._matcher,
                              self.frame_camera.size, self.map_view.camera.size,
                              self.homography_config, timer)
        space = MatchSpace.identity(frame, self._map_gray, self._map_half)
        return self.pose_from_match(space, found, counts, timer)

    def pose_from_match(self, space: MatchSpace, found: FeatureMatch, counts: dict[str, Any],
                        timer: StageTimer, mode: str = 'frame',
                        shared_covariance: FloatArray | None = None) -> LocalizationResult:
        """Run the stages after matching, shared by frame mode and flight mode.

        ``found`` holds matches and their homography in ``space`` (the images that were
        matched: the frame and the map here, a normalized view and a map level in flight
        mode); they are taken back to frame and map pixels, then decomposed, refined on the
        ground plane, given a covariance (calibrated for ``mode``) and checked (in ``space``,
        where the matcher's pixels are). ``shared_covariance`` (6 × 6, as
        `PoseCovariance`'s) is an error the pose shares with an earlier fix, added to its own
        before the checks: a tracked frame's anchor's.
        """
        frame_xy = apply_homography(space.frame_from_view, found.frame_xy)
        map_xy = apply_homography(space.map_from_level, found.map_xy)
        estimate = found.estimate
        counts = dict(counts, matches_ratio=len(frame_xy), matched_frame_xy=frame_xy,
                      matched_map_xy=map_xy, inliers=estimate.inliers,
                      inlier_mask=estimate.inlier_mask)
        timings = timer.ms
        if estimate.H is None:
            return LocalizationResult(**counts, timings_ms=timings, check='homography',
                                      failure=estimate.failure)
        H = space.to_frame_map(estimate.H)
        footprint = apply_homography(H, five_points(*self.frame_camera.size))
        choice = self._decompose(H, map_xy[estimate.inlier_mask])
        timer.lap('decompose')
        motion = choice.motion
        if motion is None:
            return LocalizationResult(**counts, H=H, decomposition=choice,
                                      footprint_xy=footprint, timings_ms=timings,
                                      check='decomposition', failure=choice.failure)
        T_world_map = self.map_view.T_world_cam
        T_world_cam = T_world_map @ motion.T_map_frame(self.map_view.plane_distance)
        inliers = estimate.inlier_mask
        frame_points = frame_xy[inliers]
        world_points = ground_points(self.map_view, map_xy[inliers])
        if self.refine:
            T_world_cam = refine_on_plane(T_world_cam, frame_points, world_points,
                                          self.frame_camera.K)
        scale = self.map_view.scale_change(T_world_cam, self.frame_camera.K)
        covariance = self.calibration_fit(mode).calibrated(
            pose_covariance(T_world_cam, frame_points, world_points, self.frame_camera.K),
            T_world_cam, scale)
        if shared_covariance is not None:
            covariance = covariance.plus(shared_covariance)
        spread = inlier_spread(frame_points, H, self.frame_camera.size,
                               self.map_view.camera.size)
        view = inlier_view_deg(frame_points, self.frame_camera.K)
        rejected = self._integrity_failure(space, found, H, T_world_cam, covariance, spread,
                                           view)
        timer.lap('refine')  # refinement, covariance and the integrity checks
        if rejected is not None:
            return LocalizationResult(**counts, H=H, decomposition=choice,
                                      footprint_xy=footprint, timings_ms=timings,
                                      check=rejected.check, failure=rejected.reason,
                                      spread=spread)
        self._previous_R = motion.R
        return LocalizationResult(**counts, H=H, decomposition=choice, T_world_cam=T_world_cam,
                                  T_map_cam=T_world_map.inverse() @ T_world_cam,
                                  footprint_xy=footprint, covariance=covariance,
                                  timings_ms=timings, spread=spread)

    def _integrity_failure(self, space: MatchSpace, found: FeatureMatch, H: FloatArray,
                           T_world_cam: RigidTransform, covariance: PoseCovariance,
                           spread: float, view_deg: float) -> IntegrityFailure | None:
        """Run the integrity checks on a refined pose (`integrity`); None if it passes.

        The rival placement is sought among the matcher's own pixels; blur compares the frame
        with the map image of ``space`` warped into it by ``H`` (frame → map).
        """
        if not self.integrity.enabled:
            return None
        estimate = found.estimate
        assert estimate.H is not None
        map_size = (space.map_image.shape[1], space.map_image.shape[0])
        rival = rival_placement(found.frame_xy, found.map_xy, estimate.inlier_mask, estimate.H,
                                space.view_size, map_size, self.homography_config)
        blur = blur_ratio(space.frame_gray, space.map_half, space.frame_to_level(H))
        evidence = PoseEvidence(float(T_world_cam.t[2]), covariance.covariance, spread,
                                estimate.inliers, len(found.frame_xy), rival, blur, view_deg)
        return check_pose(evidence, self.integrity, self.homography_config.min_inliers)

    def _decompose(self, H: FloatArray, map_inliers_xy: FloatArray) -> DecompositionChoice:
        K_map = self.map_view.camera.K
        G = normalised_homography(H, self.frame_camera.K, K_map)
        map_normalised = (map_inliers_xy - K_map[:2, 2]) / np.diag(K_map)[:2]
        return choose(decompose(G), map_normalised, self.map_view.normal_in_camera,
                      self._previous_R)
