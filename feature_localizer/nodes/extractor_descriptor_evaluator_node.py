"""Homography → decomposition → metric camera pose, and its error against ground truth.

Everything `LocalizationNode` does (``~/stats``, ``~/matches``, ``~/footprint``), plus:

- ``decomposed_homography`` (`DecomposedHomography`): the chosen decomposition, metric (the map
  camera's distance to the plane is known from the map pose); frame_id ``map_frame``.
- ``~/pose`` (``PoseStamped``): the MAV camera pose in the world frame (``world_frame``),
  refined on the ground plane.
- ``~/error`` (`LocalizationError`): against ``mav/pose_ground_truth`` (``PoseStamped`` of the
  camera in the world, from position_rotation_transform_node) interpolated at the frame stamp,
  when ground truth covers it.
- ``results_csv`` (read-only parameter; '' for none): one row per processed frame, written as it
  happens, for plotting later.
"""

from __future__ import annotations

from collections.abc import Sequence
import csv
import math
from pathlib import Path
from typing import Any, TextIO

from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from feature_localizer.core.ground_truth import pose_error, PoseBuffer, PoseError
from feature_localizer.core.localizer import LocalizationResult
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.io.pose_cdr import parse_pose_stamped
from feature_localizer.io.pose_messages import stamp_seconds
from feature_localizer.msg import DecomposedHomography, LocalizationError
from feature_localizer.nodes.conversions import rigid_to_pose
from feature_localizer.nodes.localization_node import LocalizationNode, STAGE_FIELDS
from feature_localizer.nodes.node_runner import run_node
from feature_localizer.nodes.qos import GROUND_TRUTH_QOS

NODE_NAME = 'extractor_descriptor_evaluator_node'
CSV_COLUMNS = (['stamp', 'algorithm', 'features_map', 'features_frame', 'matches', 'inliers',
                'localized', 'failure']
               + [f'{stage}_ms' for stage in STAGE_FIELDS]
               + ['x', 'y', 'z', 'qx', 'qy', 'qz', 'qw',
                  'true_x', 'true_y', 'true_z', 'true_qx', 'true_qy', 'true_qz', 'true_qw',
                  'position_error_m', 'position_error_rel_height', 'yaw_error_deg',
                  'tilt_error_deg', 'rotation_error_deg'])


class ExtractorDescriptorEvaluatorNode(LocalizationNode):
    """Publishes the decomposition and the metric pose of every localized frame."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        read_only = ParameterDescriptor(read_only=True)
        self.world_frame = self.declare_parameter('world_frame', 'world', read_only).value
        self.map_frame = self.declare_parameter('map_frame', 'cam1', read_only).value
        csv_path = self.declare_parameter('results_csv', '', read_only).value
        self.truth = PoseBuffer(horizon_s=30.0)
        self.without_truth = 0
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self._decomposed = self.create_publisher(DecomposedHomography, 'decomposed_homography',
                                                 reliable)
        self._pose = self.create_publisher(PoseStamped, '~/pose', reliable)
        self._error = self.create_publisher(LocalizationError, '~/error', reliable)
        self.create_subscription(PoseStamped, 'mav/pose_ground_truth', self._on_truth,
                                 GROUND_TRUTH_QOS, raw=True)
        self._csv_file: TextIO | None = None
        if csv_path:
            Path(csv_path).parent.mkdir(parents=True, exist_ok=True)
            self._csv_file = open(csv_path, 'w', newline='', encoding='utf-8')  # noqa: SIM115
            self._csv = csv.writer(self._csv_file)
            self._csv.writerow(CSV_COLUMNS)

    def destroy_node(self) -> None:
        """Stop processing, close the CSV file, destroy the node."""
        super().destroy_node()
        if self._csv_file is not None:
            self._csv_file.close()

    def _on_truth(self, data: bytes) -> None:
        pose = parse_pose_stamped(data)  # raw: ground truth comes at the mocap rate
        self.truth.append(pose.stamp_s, RigidTransform.from_pose(pose.position,
                                                                 pose.orientation))

    def publish_result(self, header: Header, algorithm: str,
                       result: LocalizationResult) -> None:
        """Publish decomposition, pose and error; append the CSV row."""
        truth = self.truth.interpolate(stamp_seconds(header))
        error = (pose_error(result.T_world_cam, truth)
                 if result.T_world_cam is not None and truth is not None else None)
        if result.localized:
            assert result.T_world_cam is not None and result.decomposition is not None
            self._decomposed.publish(self._decomposition(header, result))
            pose = PoseStamped()
            pose.header.stamp, pose.header.frame_id = header.stamp, self.world_frame
            pose.pose = rigid_to_pose(result.T_world_cam)
            self._pose.publish(pose)
            if error is None:
                self.without_truth += 1
            else:
                self._error.publish(self._error_message(header, error))
        if self._csv_file is not None:
            self._csv.writerow(self._row(header, algorithm, result, truth, error))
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

    def _row(self, header: Header, algorithm: str, result: LocalizationResult,
             truth: RigidTransform | None, e: PoseError | None) -> list[Any]:
        nan7 = [math.nan] * 7
        estimate = _pose_values(result.T_world_cam) if result.T_world_cam is not None else nan7
        true = _pose_values(truth) if truth is not None else nan7
        errors = ([e.position_m, e.position_rel_height, e.yaw_deg, e.tilt_deg, e.rotation_deg]
                  if e is not None else [math.nan] * 5)
        return ([f'{stamp_seconds(header):.9f}', algorithm, result.features_map,
                 result.features_frame, result.matches_ratio, result.inliers,
                 int(result.localized), result.failure or '']
                + [f'{result.timings_ms.get(stage, 0.0):.3f}' for stage in STAGE_FIELDS]
                + estimate + true + errors)


def _pose_values(T: RigidTransform) -> list[float]:
    return [float(v) for v in T.t] + [float(v) for v in T.quat_xyzw]


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C; exit status 1 on a missing map or a bad parameter."""
    return run_node(ExtractorDescriptorEvaluatorNode, NODE_NAME, args)
