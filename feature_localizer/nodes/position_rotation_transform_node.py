"""Brings mocap poses into the world frame as camera poses (the thesis's pose transform node).

Subscribes ``vicon/mav/pose`` (``geometry_msgs/PoseStamped``, or ``TransformStamped`` with
``input_type:=TransformStamped``) and publishes ``mav/pose_ground_truth`` (``PoseStamped``, the
camera pose ``T_world_cam = T_world_mocap · T_mocap_body · T_body_cam`` in ``frame_id``). The two
fixed transforms come from ``transform_file`` (see `feature_localizer.core.mocap_transform`).
Messages with NaN or infinite values, or a zero quaternion, are dropped and counted, never
republished.
"""

from __future__ import annotations

from collections.abc import Sequence
import math

from geometry_msgs.msg import PoseStamped, TransformStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Header

from feature_localizer.core.mocap_transform import load_mocap_transform
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.errors import ConfigError
from feature_localizer.io.pose_cdr import parse_pose_stamped, serialize_pose_stamped, StampedPose
from feature_localizer.nodes.conversions import (
    rigid_to_pose,
    transform_is_finite,
    transform_to_rigid,
)
from feature_localizer.nodes.node_runner import run_node
from feature_localizer.nodes.qos import GROUND_TRUTH_QOS

NODE_NAME = 'position_rotation_transform_node'
INPUT_TYPES = ('PoseStamped', 'TransformStamped')
#: Seconds between two warnings about dropped messages.
WARN_PERIOD_S = 5.0


class PositionRotationTransformNode(Node):
    """Republishes each valid mocap pose as a world-frame camera pose."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        transform_file = self.declare_parameter('transform_file', '', ParameterDescriptor(
            description='yaml with T_world_mocap (4×4) and optional T_body_cam (4×4), '
                        'or a rotation R (3×3) and translation t (3)',
            read_only=True)).value
        input_type = self.declare_parameter('input_type', 'PoseStamped', ParameterDescriptor(
            description='message type of the mocap input: PoseStamped or TransformStamped',
            read_only=True)).value
        self._frame_id = self.declare_parameter('frame_id', 'world', ParameterDescriptor(
            description='frame_id of the published poses (the world frame)')).value

        if not transform_file:
            raise ConfigError('<parameters>', 'transform_file', 'must name a yaml file')
        if input_type not in INPUT_TYPES:
            raise ConfigError('<parameters>', 'input_type',
                              f"'{input_type}' is not one of {', '.join(INPUT_TYPES)}")
        self._transform = load_mocap_transform(transform_file)
        self.dropped_invalid = 0
        self.republished = 0

        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._publisher = self.create_publisher(PoseStamped, 'mav/pose_ground_truth',
                                                GROUND_TRUTH_QOS)
        if input_type == 'PoseStamped':
            # raw: at mocap rates, decoding into message objects would cost the most
            self.create_subscription(PoseStamped, 'vicon/mav/pose', self._on_raw_pose,
                                     qos_profile_sensor_data, raw=True)
        else:
            self.create_subscription(
                TransformStamped, 'vicon/mav/pose', self._on_transform, qos_profile_sensor_data)
        self.get_logger().info(
            f'republishing {input_type} poses through {transform_file} in frame '
            f"'{self._frame_id}'")

    def _on_raw_pose(self, data: bytes) -> None:
        try:
            pose = parse_pose_stamped(data)
        except ValueError:
            self._drop('?')
            return
        values = (*pose.position, *pose.orientation)
        if not all(math.isfinite(v) for v in values) or not any(pose.orientation):
            self._drop(pose.frame_id)
            return
        T = self._transform.camera_in_world(
            RigidTransform.from_pose(pose.position, pose.orientation))
        self._publisher.publish(serialize_pose_stamped(StampedPose(
            pose.sec, pose.nanosec, self._frame_id, tuple(float(v) for v in T.t),
            tuple(float(v) for v in T.quat_xyzw))))
        self.republished += 1

    def _on_transform(self, msg: TransformStamped) -> None:
        if not transform_is_finite(msg.transform):
            self._drop(msg.header.frame_id)
            return
        self._publish(msg.header, transform_to_rigid(msg.transform))

    def _publish(self, header: Header, T_mocap_body: RigidTransform) -> None:
        out = PoseStamped()
        out.header.stamp = header.stamp
        out.header.frame_id = self._frame_id
        out.pose = rigid_to_pose(self._transform.camera_in_world(T_mocap_body))
        self._publisher.publish(out)
        self.republished += 1

    def _drop(self, frame_id: str) -> None:
        self.dropped_invalid += 1
        self.get_logger().warning(
            f"dropped a mocap pose with NaN/inf values or a zero quaternion (frame '{frame_id}'); "
            f'{self.dropped_invalid} dropped so far', throttle_duration_sec=WARN_PERIOD_S)

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        result = SetParametersResult(successful=True)
        for parameter in parameters:
            if parameter.name == 'frame_id' and not (
                    isinstance(parameter.value, str) and parameter.value):
                result.successful = False
                result.reason = 'frame_id must be a non-empty string'
        return result

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        for parameter in parameters:
            if parameter.name == 'frame_id':
                self._frame_id = parameter.value


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C; exit status 1 on a bad transform file."""
    return run_node(PositionRotationTransformNode, NODE_NAME, args)
