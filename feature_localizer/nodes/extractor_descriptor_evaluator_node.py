"""Homography → decomposition → metric camera pose, and its error against ground truth.

Everything `LocalizationNode` does (``~/stats``, ``~/matches``, ``~/footprint``), plus:

- ``decomposed_homography`` (`DecomposedHomography`): the chosen decomposition, metric (the map
  camera's distance to the plane is known from the map pose); frame_id ``map_frame``.
- ``~/pose`` (``PoseStamped``): the MAV camera pose in the world frame (``world_frame``),
  refined on the ground plane, published as soon as the frame is localized.
- ``~/pose_with_covariance`` and ``~/body_pose_with_covariance``
  (``PoseWithCovarianceStamped``, frame ``world_frame``): the camera's pose, and the MAV body's
  (through the ``T_body_cam`` parameter, else the dataset mocap.yaml's, else identity), each
  with its 6×6 covariance from the plane refinement (`pose_refinement`, calibrated). A pose
  whose covariance is not finite and positive definite goes out on ``~/pose`` only, counted as
  skipped here: never a pose with a covariance that cannot be trusted.
- ``~/odometry`` and ``~/body_odometry`` (``nav_msgs/Odometry``): the same poses with the
  velocity since the previous fix (`fix_velocity`: its covariance from both fixes', in the
  child frame's axes), ``child_frame_id`` ``camera_frame`` and ``body_frame``; only when there
  was a fix at most ``velocity_gap`` seconds before (a pose without a velocity is on the topics
  above). Frame names follow REP 105: ``map`` (the world), ``base_link`` (the body).
- ``~/error`` (`LocalizationError`): against ``mav/pose_ground_truth`` (``PoseStamped`` of the
  camera in the world, from position_rotation_transform_node) interpolated at the frame stamp.
- ``results_csv`` (read-only parameter; '' for none): one row per processed frame, for plotting
  later.

Ground truth travels through another node and may come after the frame it belongs to: a
frame's error and CSV row wait until the ground truth reaches the frame's stamp. While ground
truth keeps coming, they wait for it (it is behind, not lost: a busy machine); once none has
come for ``truth_wait`` seconds (wall clock), and the frame has waited as long, they go out with
what there is (the CSV's truth and error columns empty if none).
Before the first ground truth has arrived, frames wait without a deadline (at most
`MAX_AWAITING` of them; the oldest goes out beyond that): the ground-truth subscription may be
matched seconds after the first frames on a busy machine, and the history kept for late joiners
then brings their truth. Broken ground-truth poses are dropped and counted; a single sample
stamped far from the stream is discarded, and a stream that goes back in time (a looping
replay, a simulated clock reset) restarts the buffer; both with a warning (`PoseBuffer`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
import csv
from dataclasses import dataclass
import math
from pathlib import Path
import threading
import time
from typing import Any, TextIO

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from feature_localizer.core.fix_velocity import FixVelocity
from feature_localizer.core.ground_truth import pose_error, PoseBuffer, PoseError
from feature_localizer.core.localizer import LocalizationResult, STAGES
from feature_localizer.core.pose_refinement import attached_frame_covariance
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.io.pose_cdr import parse_pose_stamped
from feature_localizer.io.pose_messages import stamp_seconds
from feature_localizer.msg import DecomposedHomography, FrameStatistics, LocalizationError
from feature_localizer.nodes.conversions import (
    odometry_message,
    pose_with_covariance,
    rigid_to_pose,
)
from feature_localizer.nodes.localization_node import LocalizationNode
from feature_localizer.nodes.node_runner import run_node
from feature_localizer.nodes.parameters import (
    non_empty,
    ParameterError,
    ParameterSpec,
    positive,
)
from feature_localizer.nodes.publishing import publish_if_heard
from feature_localizer.nodes.qos import GROUND_TRUTH_QOS

NODE_NAME = 'extractor_descriptor_evaluator_node'
#: Frames that may wait for ground truth (20 s at 30 Hz); the oldest goes out beyond that.
MAX_AWAITING = 600
#: Seconds without ground truth before the node reports it silent.
TRUTH_SILENT_AFTER_S = 3.0
BROKEN_TRUTH = 'broken ground-truth pose'
CSV_COLUMNS = (['stamp', 'algorithm', 'features_map', 'features_frame', 'matches', 'inliers',
                'localized', 'failure', 'check', 'mode', 'prior_source']
               + [f'{stage}_ms' for stage in STAGES]
               + ['x', 'y', 'z', 'qx', 'qy', 'qz', 'qw',
                  'true_x', 'true_y', 'true_z', 'true_qx', 'true_qy', 'true_qz', 'true_qw',
                  'position_error_m', 'position_error_rel_height', 'yaw_error_deg',
                  'tilt_error_deg', 'rotation_error_deg',
                  'sigma_x_m', 'sigma_y_m', 'sigma_z_m', 'sigma_yaw_deg'])

PARAMETERS = (
    ParameterSpec('world_frame', 'map', 'frame_id of the poses and errors (REP 105: map)',
                  read_only=True, check=non_empty),
    ParameterSpec('camera_frame', 'cam0_optical_frame', "child_frame_id of ~/odometry (the "
                  "camera's optical frame)", read_only=True, check=non_empty),
    ParameterSpec('body_frame', 'base_link', 'child_frame_id of ~/body_odometry (REP 105: '
                  'base_link)', read_only=True, check=non_empty),
    ParameterSpec('velocity_gap', 0.5, 'longest time, in seconds, between two fixes that '
                  'still gives a velocity on the odometry topics', read_only=True, low=0.0,
                  high=3600.0, check=positive),
    ParameterSpec('map_frame', 'cam1', 'frame_id of the decomposition (the map camera)',
                  read_only=True, check=non_empty),
    ParameterSpec('results_csv', '', "file to write one row per processed frame to ('' for "
                  'none)', read_only=True),
    ParameterSpec('truth_wait', 2.0, 'seconds without ground truth (and at least as long '
                  "waited) before a frame's error and CSV row go out without it", low=0.0,
                  high=3600.0),
)


@dataclass(frozen=True)
class _Awaiting:
    """A processed frame waiting for the ground truth of its stamp."""

    stamp: float
    header: Header
    algorithm: str
    result: LocalizationResult
    deadline: float
    #: ``frame``, or flight mode's ``prior``/``global``/``lost``; and the prior's source.
    mode: str
    prior_source: str


class ExtractorDescriptorEvaluatorNode(LocalizationNode):
    """Publishes the decomposition and the metric pose of every localized frame."""

    def __init__(self, **options: Any) -> None:
        super().__init__(NODE_NAME, PARAMETERS, **options)
        self.world_frame = self.parameters['world_frame']
        self.map_frame = self.parameters['map_frame']
        self._csv_file, self._csv = _open_csv(self.parameters['results_csv'])
        self.truth = PoseBuffer(horizon_s=30.0)
        self._truth_lock = threading.Lock()  # guards truth, the frames awaiting it, the CSV
        self._awaiting: deque[_Awaiting] = deque()
        self._truth_heard: float | None = None  # wall time of the last ground truth taken
        self.health.expect('truth', TRUTH_SILENT_AFTER_S,
                           'ground truth on mav/pose_ground_truth')
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self._decomposed = self.create_publisher(DecomposedHomography, 'decomposed_homography',
                                                 reliable)
        self._pose = self.create_publisher(PoseStamped, '~/pose', reliable)
        self._pose_cov = self.create_publisher(PoseWithCovarianceStamped,
                                               '~/pose_with_covariance', reliable)
        self._body_pose_cov = self.create_publisher(PoseWithCovarianceStamped,
                                                    '~/body_pose_with_covariance', reliable)
        self._T_cam_body = self.T_body_cam.inverse()
        self._odometry = self.create_publisher(Odometry, '~/odometry', reliable)
        self._body_odometry = self.create_publisher(Odometry, '~/body_odometry', reliable)
        self._camera_velocity = FixVelocity(self.parameters['velocity_gap'])
        self._body_velocity = FixVelocity(self.parameters['velocity_gap'])
        self._error = self.create_publisher(LocalizationError, '~/error', reliable)
        self.inputs_matched.watch(self.create_subscription(
            PoseStamped, 'mav/pose_ground_truth', self._on_truth, GROUND_TRUTH_QOS, raw=True))
        self.create_timer(0.1, self._settle_overdue)
        self._constructed = True

    def finish(self) -> None:
        """Stop processing, settle the frames still waiting for truth, close the CSV file."""
        super().finish()
        with self._truth_lock:
            self._settle(flush=True)  # while the publishers still exist
            if self._csv_file is not None:
                self._csv_file.close()
                self._csv_file = None

    # --- ground truth -----------------------------------------------------------------------

    def _on_truth(self, data: bytes) -> None:
        self.health.heard('truth')
        try:
            pose = parse_pose_stamped(data)  # raw: ground truth comes at the mocap rate
            T = pose.transform()
        except ValueError as err:
            self.health.skip(BROKEN_TRUTH, str(err))
            return
        with self._truth_lock:
            self._truth_heard = time.monotonic()
            late = self.truth.late
            jump = self.truth.append(pose.stamp_s, T)
            if self.truth.late > late:
                self.health.count('late ground truth dropped')
            self._settle()
        if jump is not None:
            self.health.count(f'ground-truth time jumps ({jump.kind})')
            self.get_logger().warning(jump.describe())

    def _settle_overdue(self) -> None:
        with self._truth_lock:
            self._settle()

    def _settle(self, flush: bool = False) -> None:
        """Finish the waiting frames whose truth has come or whose wait is over (in order)."""
        now = time.monotonic()
        while self._awaiting:
            item = self._awaiting[0]
            latest = self.truth.latest_stamp
            if len(self._awaiting) > MAX_AWAITING:
                waited_out = True
            elif latest is None or self._truth_heard is None:  # none yet: no deadline
                waited_out = False
            else:  # the truth has passed the frame, or has been silent as long as it waited
                deadline = max(item.deadline, self._truth_heard + self.parameters['truth_wait'])
                waited_out = latest >= item.stamp or now >= deadline
            if not (flush or waited_out):
                return
            self._awaiting.popleft()
            self._finish(item, self.truth.interpolate(item.stamp))

    # --- results ----------------------------------------------------------------------------

    def publish_result(self, header: Header, algorithm: str, result: LocalizationResult,
                       stats: FrameStatistics) -> None:
        """Publish decomposition and pose now; error and CSV row once the truth is there."""
        if result.localized:
            assert result.T_world_cam is not None and result.decomposition is not None
            publish_if_heard(self._decomposed, self._decomposition, header, result)
            pose = PoseStamped()
            pose.header.stamp, pose.header.frame_id = header.stamp, self.world_frame
            pose.pose = rigid_to_pose(result.T_world_cam)
            publish_if_heard(self._pose, lambda: pose)
            self._publish_with_covariance(pose.header, result)
        deadline = time.monotonic() + self.parameters['truth_wait']
        with self._truth_lock:
            self._awaiting.append(_Awaiting(stamp_seconds(header), header, algorithm, result,
                                            deadline, stats.mode, stats.prior_source))
            self._settle()

    def _publish_with_covariance(self, header: Header, result: LocalizationResult) -> None:
        assert result.T_world_cam is not None
        if result.covariance is None or not result.covariance.is_valid:
            self.health.skip('invalid covariance', 'pose published without covariance')
            return
        covariance = result.covariance.covariance
        publish_if_heard(self._pose_cov, pose_with_covariance, result.T_world_cam, covariance,
                         header)
        T_world_body, body_covariance = attached_frame_covariance(
            result.T_world_cam, covariance, self._T_cam_body)
        publish_if_heard(self._body_pose_cov, pose_with_covariance, T_world_body,
                         body_covariance, header)
        stamp = stamp_seconds(header)
        for velocity, publisher, child, T, C in (
                (self._camera_velocity, self._odometry, self.parameters['camera_frame'],
                 result.T_world_cam, covariance),
                (self._body_velocity, self._body_odometry, self.parameters['body_frame'],
                 T_world_body, body_covariance)):
            twist = velocity.update(stamp, T, C)
            if twist is None:
                self.health.count(f'{child} fixes without velocity')
                continue
            publish_if_heard(publisher, odometry_message, T, C, twist, header, child)

    def _finish(self, item: _Awaiting, truth: RigidTransform | None) -> None:
        result = item.result
        error = (pose_error(result.T_world_cam, truth)
                 if result.T_world_cam is not None and truth is not None else None)
        if error is not None:
            publish_if_heard(self._error, self._error_message, item.header, error)
        elif result.localized:
            self.health.count('localized without ground truth')
        if self._csv is not None and self._csv_file is not None:
            self._csv.writerow(self._row(item, truth, error))
            self._csv_file.flush()

    def _decomposition(self, header: Header, result: LocalizationResult) -> DecomposedHomography:
        assert result.decomposition is not None and result.decomposition.motion is not None
        motion = result.decomposition.motion
        T = motion.T_map_frame(self.map_view.plane_distance)
        msg = DecomposedHomography()
        msg.header.stamp, msg.header.frame_id = header.stamp, self.map_frame
        qx, qy, qz, qw = (float(v) for v in T.quat_xyzw)
        msg.rotation_cam1_cam2.x, msg.rotation_cam1_cam2.y = qx, qy
        msg.rotation_cam1_cam2.z, msg.rotation_cam1_cam2.w = qz, qw
        t = msg.translation_cam1_cam2
        t.x, t.y, t.z = (float(v) for v in T.t)
        n = msg.normalvector
        n.x, n.y, n.z = (float(v) for v in motion.normal)
        return msg

    def _error_message(self, header: Header, error: PoseError) -> LocalizationError:
        msg = LocalizationError()
        msg.header.stamp, msg.header.frame_id = header.stamp, self.world_frame
        msg.position_m, msg.position_rel_height = error.position_m, error.position_rel_height
        msg.yaw_deg, msg.tilt_deg = error.yaw_deg, error.tilt_deg
        msg.rotation_deg = error.rotation_deg
        return msg

    def _row(self, item: _Awaiting, truth: RigidTransform | None,
             e: PoseError | None) -> list[Any]:
        result = item.result
        nan7 = [math.nan] * 7
        estimate = _pose_values(result.T_world_cam) if result.T_world_cam is not None else nan7
        true = _pose_values(truth) if truth is not None else nan7
        errors = ([e.position_m, e.position_rel_height, e.yaw_deg, e.tilt_deg, e.rotation_deg]
                  if e is not None else [math.nan] * 5)
        sigmas = (list(result.covariance.xyz_yaw_sigmas) if result.covariance is not None
                  else [math.nan] * 4)
        return ([f'{item.stamp:.9f}', item.algorithm, result.features_map,
                 result.features_frame, result.matches_ratio, result.inliers,
                 int(result.localized), result.failure or '', result.check or '', item.mode,
                 item.prior_source]
                + [f'{result.timings_ms.get(stage, 0.0):.3f}' for stage in STAGES]
                + estimate + true + errors + sigmas)


def _open_csv(path: str) -> tuple[TextIO | None, Any]:
    """Open the results file and write its header; a path that cannot be written is refused."""
    if not path:
        return None, None
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        stream = open(path, 'w', newline='', encoding='utf-8')  # noqa: SIM115
    except OSError as err:
        raise ParameterError('results_csv', f'cannot write {path}: {err.strerror or err}'
                             ) from err
    writer = csv.writer(stream)
    writer.writerow(CSV_COLUMNS)
    stream.flush()
    return stream, writer


def _pose_values(T: RigidTransform) -> list[float]:
    return [float(v) for v in T.t] + [float(v) for v in T.quat_xyzw]


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C; exit status 1 on a missing map or a bad parameter."""
    return run_node(ExtractorDescriptorEvaluatorNode, NODE_NAME, args)
