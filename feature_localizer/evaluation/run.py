"""Run a dataset's camera frames through the core pipeline and compare with mocap ground truth.

The same `Localizer` the nodes run, on every (or every n-th) frame of the dataset's image topic:
undistorted with the camchain's cam0 model, localized against the map, and compared with the
ground-truth camera pose interpolated at the frame's stamp (`Dataset.ground_truth`). A frame
that does not decode is a failed frame with its reason, not the end of the run; a damaged bag
is evaluated up to the damage, which the report names (`evaluation_warnings`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import math
from pathlib import Path
import time
from typing import Any

import numpy as np

from feature_localizer.core.covariance_calibration import CovarianceCalibration
from feature_localizer.core.flight import (
    check_mode,
    FlightConfig,
    FlightLocalizer,
    FlightResult,
    Hints,
)
from feature_localizer.core.ground_truth import heading_deg, pose_error, rmse, wrap_deg
from feature_localizer.core.integrity import IntegrityConfig
from feature_localizer.core.localizer import LocalizationResult, Localizer
from feature_localizer.core.map_view import MapView
from feature_localizer.core.pose_refinement import xyz_yaw_sigmas
from feature_localizer.core.prior import Prior
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.core.sensor_priors import SensorBuffer
from feature_localizer.core.tracking import DEFAULT_TRACKING, TrackingConfig
from feature_localizer.core.undistortion import Undistorter
from feature_localizer.evaluation.criteria import CHI2_3DOF_95, is_correct, is_false_fix
from feature_localizer.io.bag_reader import BagReader
from feature_localizer.io.dataset import Dataset, GroundTruth
from feature_localizer.io.image_messages import ImageEncodingError, to_opencv
from feature_localizer.io.pose_messages import stamp_seconds

#: Algorithms evaluated when none are named: the thesis's four and the other single ones.
DEFAULT_ALGORITHMS = ('SIFT', 'SURF', 'USURF', 'ORB', 'AKAZE', 'BRISK')

Progress = Callable[[int, int], None]
#: How the failure of a frame whose message does not decode begins.
UNDECODABLE = 'undecodable frame'
#: The per-frame CSV's columns of `FrameRecord.prior_widening`.
WIDENING_COLUMNS = ('prior_widening_xy', 'prior_widening_z', 'prior_widening_yaw',
                    'prior_widening_tilt')


@dataclass(frozen=True)
class FrameRecord:
    """One frame's result; errors are None when not localized or without ground truth."""

    index: int
    stamp: float
    height_m: float
    scale: float
    yaw_gt_deg: float
    yaw_diff_deg: float
    features_map: int
    features_frame: int
    matches_ratio: int
    inliers: int
    inlier_ratio: float
    localized: bool
    position_error_m: float | None
    position_error_rel_height: float | None
    yaw_error_deg: float | None
    tilt_error_deg: float | None
    ms: float
    #: Angle of the rotation between estimated and true orientation (degrees).
    rotation_error_deg: float | None = None
    #: Estimate minus truth, world x, y, z (m).
    position_error_xyz_m: tuple[float, float, float] | None = None
    #: 6×6 pose covariance (`pose_refinement.PoseCovariance`: world x, y, z in m, then
    #: rotation about world x, y, z in rad), rows.
    covariance: list[list[float]] | None = None
    #: Normalised estimation error squared of the position: e·Σ⁻¹·e (3 degrees of freedom).
    position_nees: float | None = None
    #: Milliseconds per pipeline stage (`Localizer` STAGES that ran).
    stage_ms: dict[str, float] = field(default_factory=dict)
    #: Why the frame was not localized (None if it was).
    failure: str | None = None
    #: The check that failed it (`Localizer` STAGE_CHECKS, `integrity.CHECKS`); None if
    #: localized.
    check: str | None = None
    #: `integrity.inlier_spread` of the inliers (None before there was a pose).
    inlier_spread: float | None = None
    #: Flight mode's mode for the frame (`flight.FLIGHT_MODES`); None in frame mode.
    mode: str | None = None
    #: Where the frame's prior came from (`prior.Prior.source`), None without one.
    prior_source: str | None = None
    #: How many times the prior's σ were widened (`prior.Prior.widening`: horizontal
    #: position, height, yaw, tilt), None without a prior.
    prior_widening: tuple[float, float, float, float] | None = None
    T_world_est: RigidTransform | None = field(default=None, repr=False)
    T_world_true: RigidTransform | None = field(default=None, repr=False)

    def document(self) -> dict[str, Any]:
        """Return the per-frame JSON object."""
        keys = ('index', 'stamp', 'height_m', 'scale', 'yaw_gt_deg', 'yaw_diff_deg',
                'features_map', 'features_frame', 'matches_ratio', 'inliers', 'inlier_ratio',
                'localized', 'position_error_m', 'position_error_rel_height', 'yaw_error_deg',
                'tilt_error_deg', 'rotation_error_deg', 'position_error_xyz_m', 'covariance',
                'position_nees', 'ms', 'stage_ms', 'failure', 'check', 'inlier_spread',
                'mode', 'prior_source', 'prior_widening')
        document = {key: getattr(self, key) for key in keys}
        for key in ('position_error_xyz_m', 'prior_widening'):
            if document[key] is not None:
                document[key] = list(document[key])
        return document

    def csv_row(self) -> dict[str, Any]:
        """Return the per-frame CSV row: the JSON object with σ of x, y, z and yaw flat."""
        row = {k: v for k, v in self.document().items()
               if k not in ('covariance', 'position_error_xyz_m', 'stage_ms', 'prior_widening')}
        flat = (('sigma_x_m', 'sigma_y_m', 'sigma_z_m', 'sigma_yaw_deg'), self.sigmas()), (
            WIDENING_COLUMNS, self.prior_widening)
        for names, values in flat:
            row.update(zip(names, values or (None,) * 4, strict=True))
        return row

    def sigmas(self) -> tuple[float, float, float, float] | None:
        """Return the standard deviations of world x, y, z (m) and yaw (deg, about world z)."""
        return None if self.covariance is None else xyz_yaw_sigmas(np.asarray(self.covariance))


@dataclass(frozen=True)
class AlgorithmReport:
    """Every frame of one algorithm on one dataset, and the summary of them."""

    algorithm: str
    frames: tuple[FrameRecord, ...]
    #: Where the bag is damaged, if it is: the frames are those before the damage.
    damage: str | None = None
    #: ``frame`` or ``flight`` (`flight.LOCALIZER_MODES`).
    mode: str = 'frame'
    #: Flight mode: what its priors could come from (``own fixes``, ``imu``, ``range``,
    #: ``initial_pose``), and its `flight.FlightCounts`.
    prior_inputs: tuple[str, ...] = ()
    flight_counts: dict[str, Any] = field(default_factory=dict)

    @property
    def localized(self) -> int:
        """Frames with a metric pose."""
        return sum(f.localized for f in self.frames)

    @property
    def success_rate(self) -> float:
        """Localized frames over frames."""
        return self.localized / len(self.frames) if self.frames else 0.0

    @property
    def undecodable(self) -> list[FrameRecord]:
        """Frames whose message did not decode."""
        return [f for f in self.frames if f.failure and f.failure.startswith(UNDECODABLE)]

    @property
    def timed_ms(self) -> list[float]:
        """Milliseconds of each frame that went through the pipeline."""
        return [f.ms for f in self.frames if math.isfinite(f.ms)]

    @property
    def correct(self) -> int:
        """Localized frames within `criteria.is_correct`'s thresholds."""
        return sum(f.localized and is_correct(f.position_error_rel_height, f.rotation_error_deg)
                   for f in self.frames)

    @property
    def false_fixes(self) -> int:
        """Localized frames more than 5 % of the height or 5° off (`criteria.is_false_fix`)."""
        return sum(f.localized and is_false_fix(f.position_error_rel_height,
                                                f.rotation_error_deg) for f in self.frames)

    @property
    def with_truth(self) -> int:
        """Frames the ground truth covers."""
        return sum(f.T_world_true is not None for f in self.frames)

    def _errors(self, name: str) -> list[float]:
        return [v for f in self.frames if (v := getattr(f, name)) is not None]

    def summary(self) -> dict[str, Any]:
        """Return the JSON summary (without the per-frame list)."""
        ms = self.timed_ms
        ratios = [f.inlier_ratio for f in self.frames if f.matches_ratio]
        return {
            'algorithm': self.algorithm, 'frames': len(self.frames), 'localized': self.localized,
            'success_rate': self.success_rate,
            'correct_rate': self.correct / len(self.frames) if self.frames else 0.0,
            'false_fixes': self.false_fixes,
            'position_rmse_m': rmse(self._errors('position_error_m')),
            'position_rmse_rel_height': rmse(self._errors('position_error_rel_height')),
            'yaw_rmse_deg': rmse(self._errors('yaw_error_deg')),
            'tilt_rmse_deg': rmse(self._errors('tilt_error_deg')),
            'median_ms': float(np.median(ms)) if ms else math.nan,
            'mean_inlier_ratio': float(np.mean(ratios)) if ratios else 0.0,
            'frames_with_ground_truth': self.with_truth,
            'undecodable_frames': len(self.undecodable), 'bag_damage': self.damage,
            **self._calibration(), 'mode': self.mode,
            **({'prior_inputs': list(self.prior_inputs), **self.flight_counts}
               if self.mode == 'flight' else {}),
        }

    def _calibration(self) -> dict[str, float | int]:
        """How well the covariances describe the errors: the 95 % ellipsoid share and NEES."""
        nees = self._errors('position_nees')
        inside = sum(v <= CHI2_3DOF_95 for v in nees)
        return {'frames_with_covariance': len(nees),
                'inside_95_ellipsoid': inside / len(nees) if nees else math.nan,
                'mean_position_nees': float(np.mean(nees)) if nees else math.nan}

    def document(self) -> dict[str, Any]:
        """Return the JSON object of the report: the summary and ``per_frame``."""
        return {**self.summary(), 'per_frame': [f.document() for f in self.frames]}


@dataclass(frozen=True)
class EvaluationInputs:
    """What every algorithm's run over one dataset shares, read once.

    The map, the undistortion of cam0, the ground truth from the bag's mocap topic, and the
    number of frames on the image topic.
    """

    dataset: Dataset
    map_view: MapView
    undistorter: Undistorter
    ground_truth: GroundTruth
    frame_count: int

    @classmethod
    def of(cls, dataset: Dataset) -> EvaluationInputs:
        """Read the map and the ground truth of ``dataset`` and check its frames are there.

        Raises
        ------
        ConfigError
            For a missing part of the dataset, naming the file and key to blame.

        """
        frames = dataset.image_stream()
        return cls(dataset, dataset.map_view(), Undistorter(dataset.camera),
                   dataset.ground_truth(), frames.count)


#: Frames each variant of `evaluate_side_by_side` takes in a turn: a second of a 30 Hz camera,
#: long against a cache's life and short against the machine's swings. Frame by frame instead,
#: over survey_30hz: ORB's tracked frames 55.7 frames/s against 81.4 alone in the same hour,
#: its frame mode 19.5 against 24.8; SIFT's tracked 47.5 against 50.4.
SIDE_BY_SIDE_BLOCK = 30


@dataclass(frozen=True)
class Variant:
    """One way of running the pipeline over a dataset's frames (`evaluate_side_by_side`).

    ``mode`` ``'frame'`` or ``'flight'`` (`flight.LOCALIZER_MODES`); ``tracking`` is flight
    mode's (`tracking.AnchoredPoints`; None: detect every frame).
    """

    mode: str = 'frame'
    tracking: TrackingConfig | None = DEFAULT_TRACKING

    def __post_init__(self) -> None:
        """Refuse an unknown mode."""
        check_mode(self.mode)

    @property
    def paced(self) -> bool:
        """Whether its frames come at the camera's pace.

        Flight mode re-anchoring in the background races the frames tracked meanwhile; they
        come at the camera's pace, as in the nodes, not as fast as the foreground takes them.
        """
        return self.mode == 'flight' and self.tracking is not None and self.tracking.background


def evaluate(inputs: EvaluationInputs, algorithm: str, every: int = 1,
             progress: Progress | None = None, integrity: IntegrityConfig | None = None,
             calibration: CovarianceCalibration | None = None, mode: str = 'frame',
             sensors: bool = True, initial_pose: Prior | None = None,
             cache_dir: Path | None = None,
             tracking: TrackingConfig | None = DEFAULT_TRACKING) -> AlgorithmReport:
    """Localize every ``every``-th frame of the dataset with ``algorithm``.

    ``integrity`` configures the checks a pose must pass (default: on, `IntegrityConfig`),
    ``calibration`` the covariance's (default: the packaged one; `Localizer`). ``mode``
    ``'flight'`` runs the frames in order through a `flight.FlightLocalizer` whose priors come
    only from its own fixes, the bag's IMU and rangefinder (unless ``sensors`` is False) and
    ``initial_pose`` for the first frame: never from the ground truth; its map index is
    cached in ``cache_dir`` (default: `map_index.default_cache_dir`); ``tracking`` follows each
    fix's inliers into the next frames instead of detecting them (`tracking.AnchoredPoints`;
    None: detect every frame).

    Raises
    ------
    ValueError
        For an unknown algorithm or mode (before any frame is read).

    """
    return evaluate_side_by_side(inputs, algorithm, (Variant(mode, tracking),), every, progress,
                                 integrity, calibration, sensors, initial_pose, cache_dir)[0]


def evaluate_side_by_side(inputs: EvaluationInputs, algorithm: str,
                          variants: tuple[Variant, ...], every: int = 1,
                          progress: Progress | None = None,
                          integrity: IntegrityConfig | None = None,
                          calibration: CovarianceCalibration | None = None,
                          sensors: bool = True, initial_pose: Prior | None = None,
                          cache_dir: Path | None = None,
                          block: int = SIDE_BY_SIDE_BLOCK) -> tuple[AlgorithmReport, ...]:
    """Localize every ``every``-th frame with each of ``variants``, in turns; a report each.

    Each frame is read, decoded and undistorted once and given to every variant, each with a
    localizer of its own (`evaluate` describes the other arguments): ``block`` frames to one
    variant, the same frames to the next, and so on, the order rotating from block to block.
    Every variant's times are so taken under the same conditions of the machine, whose speed
    swings by 2–2.6× over hours and by a third within minutes, and the ratios of their frames/s
    hold within the run: one variant after the other, SIFT's flight mode over frame mode on
    survey_30hz was 5.7× and 6.7× in two runs of the same hour, its tracked frames 10.2–17.7 ms
    in median from one minute to the next. Not frame by frame: a variant's data left the
    caches while the others ran, and ORB's tracking lost a third of its frames/s
    (`SIDE_BY_SIDE_BLOCK`). Each variant's results are those it gives alone.

    Raises
    ------
    ValueError
        For an unknown algorithm, no variants, a block under 1, or a paced variant (background
        re-anchoring) beside others (before any frame is read).

    """
    if not variants or (len(variants) > 1 and any(v.paced for v in variants)):
        raise ValueError('give one variant or more, and a paced one (background re-anchoring) '
                         'alone')
    if block < 1:
        raise ValueError(f'block must be ≥ 1 frame, got {block}')
    runs = [_VariantRun(inputs, algorithm, variant, integrity, calibration, initial_pose,
                        cache_dir) for variant in variants]
    flying = any(run.flight is not None for run in runs)
    hints = (read_sensors(inputs.dataset) if flying and sensors
             else SensorBuffer(inputs.dataset.mocap.T_body_cam))
    total = (inputs.frame_count + every - 1) // every
    pace = CameraPace() if variants[0].paced else None
    frames: list[_DecodedFrame] = []
    handed_at = block if len(runs) > 1 else 1  # one variant: each frame at once (paced)

    def hand_over() -> None:
        if not frames:
            return
        turn = (len(runs[0].records) // block) % len(runs)
        for run in runs[turn:] + runs[:turn]:
            for frame in frames:
                run.take(frame)
        frames.clear()
        if progress is not None:
            progress(len(runs[0].records), total)

    with BagReader(inputs.dataset.bag) as bag:
        for index, item in enumerate(bag.messages([inputs.dataset.image_topic], strict=False)):
            if index % every:
                continue
            stamp = stamp_seconds(item.message.header)
            if pace is not None:
                pace.wait_for(stamp)
            try:
                image = inputs.undistorter.undistort_image(to_opencv(item.message))
            except ImageEncodingError as err:
                frames.append(_DecodedFrame(index, stamp, None, f'{UNDECODABLE}: {err}'))
            else:
                frames.append(_DecodedFrame(index, stamp, image, None,
                                            hints.hints(stamp) if flying else None))
            if len(frames) >= handed_at:
                hand_over()
        hand_over()
        damage = None if bag.damage is None else str(bag.damage)
    return tuple(run.report(damage, hints) for run in runs)


@dataclass(frozen=True)
class _DecodedFrame:
    """A frame read for `evaluate_side_by_side`: undistorted, or why it did not decode."""

    index: int
    stamp: float
    image: Any
    failure: str | None
    hints: Hints | None = None


class _VariantRun:
    """One variant's localizers and the records of the frames it was given."""

    def __init__(self, inputs: EvaluationInputs, algorithm: str, variant: Variant,
                 integrity: IntegrityConfig | None, calibration: CovarianceCalibration | None,
                 initial_pose: Prior | None, cache_dir: Path | None) -> None:
        self.inputs = inputs
        self.localizer = Localizer(inputs.map_view, inputs.undistorter.output, algorithm,
                                   integrity=integrity, covariance_calibration=calibration)
        self.flight = (FlightLocalizer(self.localizer, FlightConfig(tracking=variant.tracking),
                                       cache_dir=cache_dir)
                       if variant.mode == 'flight' else None)
        if self.flight is not None:
            self.flight.prepare_reanchoring()  # a background variant's process, before frames
        self.initial_pose = initial_pose if self.flight is not None else None
        if self.flight is not None and initial_pose is not None:
            self.flight.set_initial_pose(initial_pose)
        self.records: list[FrameRecord] = []

    def take(self, frame: _DecodedFrame) -> None:
        """Localize ``frame`` (or fail it if it did not decode) and record it."""
        outcome: FlightResult | None = None
        if frame.image is None:
            result = LocalizationResult(features_map=0, failure=frame.failure, check='decode')
        elif self.flight is None:
            result = self.localizer.localize(frame.image)
        else:
            outcome = self.flight.localize(frame.image, frame.stamp, frame.hints)
            result = outcome.result
        self.records.append(_record(frame.index, frame.stamp, result, self.inputs, outcome))

    def report(self, damage: str | None, hints: SensorBuffer) -> AlgorithmReport:
        """Return the report of the frames recorded (a flight localizer is closed first)."""
        name, records = self.localizer.algorithm.name, tuple(self.records)
        if self.flight is None:
            return AlgorithmReport(name, records, damage)
        inputs_used = ('own fixes', *hints.kinds,
                       *(('initial_pose',) if self.initial_pose is not None else ()))
        self.flight.close()
        counts = self.flight.counts
        return AlgorithmReport(name, records, damage, 'flight', inputs_used,
                               {'modes': dict(counts.modes), **counts.counters(),
                                'refused': dict(counts.refused | hints.refused)})


class CameraPace:
    """Holds frames back until their time comes, by their stamps, at the camera's rate."""

    def __init__(self) -> None:
        self._start: tuple[float, float] | None = None  # first stamp, wall time then

    def wait_for(self, stamp: float) -> None:
        """Return when ``stamp`` is due (at once for the first, or one that is late)."""
        now = time.monotonic()
        if self._start is None or stamp < self._start[0]:
            self._start = (stamp, now)
            return
        due = self._start[1] + (stamp - self._start[0])
        if due > now:
            time.sleep(due - now)


#: Message types flight mode takes hints from.
IMU_TYPE, RANGE_TYPE = 'sensor_msgs/msg/Imu', 'sensor_msgs/msg/Range'


def read_sensors(dataset: Dataset) -> SensorBuffer:
    """Read the bag's IMU attitudes and ranges (its first topic of each type), bad ones counted.

    Stamps are the messages' header stamps (the camera's clock, as the frames'); absent topics
    give no hints.
    """
    buffer = SensorBuffer(dataset.mocap.T_body_cam)
    with BagReader(dataset.bag) as bag:
        kinds: dict[str, str] = {}
        for name, info in sorted(bag.topics.items()):
            if info.msgtype in (IMU_TYPE, RANGE_TYPE):
                kinds.setdefault(info.msgtype, name)
        topics = list(kinds.values())
        if not topics:
            return buffer
        for item in bag.messages(topics, strict=False):
            message, stamp = item.message, stamp_seconds(item.message.header)
            if item.topic == kinds.get(IMU_TYPE):
                q = message.orientation
                buffer.add_imu(stamp, [q.x, q.y, q.z, q.w])
            else:
                buffer.add_range(stamp, float(message.range), float(message.min_range),
                                 float(message.max_range))
    return buffer


def evaluation_warnings(inputs: EvaluationInputs, report: AlgorithmReport) -> list[str]:
    """Return what the reader of an evaluation must know beside the table, a line each.

    Broken mocap samples, a damaged bag, undecodable frames, and frames the ground truth does
    not cover (a wrong ``time_offset_s`` leaves every error blank).
    """
    lines = inputs.ground_truth.warnings()
    if report.damage is not None and inputs.ground_truth.damage is None:
        lines.append(f'the bag is damaged; evaluated the {len(report.frames)} frame(s) before '
                     f'the damage: {report.damage}')
    elif report.damage is not None:
        lines.append(f'evaluated the {len(report.frames)} frame(s) before the damage')
    if report.undecodable:
        lines.append(f'{len(report.undecodable)} frame(s) did not decode and count as not '
                     f'localized (the first: {report.undecodable[0].failure})')
    frames = len(report.frames)
    if frames and report.with_truth < frames:
        track = inputs.ground_truth.track
        span = (f'{track.stamps[0]:.3f}–{track.stamps[-1]:.3f} s' if len(track)
                else 'no samples')
        lines.append(f'ground truth covers {report.with_truth} of {frames} frame(s) (frames '
                     f'{report.frames[0].stamp:.3f}–{report.frames[-1].stamp:.3f} s, ground '
                     f'truth {span} after time_offset_s {inputs.dataset.mocap.time_offset_s:g}):'
                     ' errors are blank for the others; check mocap.yaml time_offset_s')
    return lines


def _record(index: int, stamp: float, result: LocalizationResult,
            inputs: EvaluationInputs, outcome: FlightResult | None = None) -> FrameRecord:
    map_view = inputs.map_view
    T_true = inputs.ground_truth.track.interpolate(stamp)
    height = float(T_true.t[2]) if T_true is not None else math.nan
    error = (pose_error(result.T_world_cam, T_true)
             if result.T_world_cam is not None and T_true is not None else None)
    yaw = heading_deg(T_true) if T_true is not None else math.nan
    covariance = result.covariance
    offset_xyz, nees = None, None
    if result.T_world_cam is not None and T_true is not None:
        offset = result.T_world_cam.t - T_true.t
        x, y, z = (float(v) for v in offset)
        offset_xyz = (x, y, z)
        if covariance is not None and covariance.is_valid:
            nees = float(offset @ np.linalg.solve(covariance.covariance[:3, :3], offset))
    return FrameRecord(
        index=index, stamp=stamp, height_m=height,
        scale=_scale(map_view, inputs.undistorter, T_true), yaw_gt_deg=yaw,
        yaw_diff_deg=wrap_deg(yaw - heading_deg(map_view.T_world_cam)),
        features_map=result.features_map, features_frame=result.features_frame,
        matches_ratio=result.matches_ratio, inliers=result.inliers,
        inlier_ratio=float(result.inlier_ratio), localized=result.localized,
        position_error_m=error.position_m if error else None,
        rotation_error_deg=error.rotation_deg if error else None,
        position_error_xyz_m=offset_xyz,
        covariance=None if covariance is None else covariance.covariance.tolist(),
        position_nees=nees,
        position_error_rel_height=error.position_rel_height if error else None,
        yaw_error_deg=error.yaw_deg if error else None,
        tilt_error_deg=error.tilt_deg if error else None,
        ms=float(result.timings_ms.get('total', math.nan)),
        stage_ms={k: float(v) for k, v in result.timings_ms.items()},
        failure=result.failure, check=result.check, inlier_spread=result.spread,
        mode=None if outcome is None else outcome.mode,
        prior_source=None if outcome is None or outcome.prior is None else outcome.prior.source,
        prior_widening=None if outcome is None or outcome.prior is None
        else outcome.prior.widening,
        T_world_est=result.T_world_cam, T_world_true=T_true)


def _scale(map_view: MapView, undistorter: Undistorter, T_true: RigidTransform | None) -> float:
    """Map GSD over frame GSD at the true pose (`MapView.scale_change` inverted)."""
    if T_true is None:
        return math.nan
    return 1.0 / map_view.scale_change(T_true, undistorter.output.K)
