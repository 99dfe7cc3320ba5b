"""Brings mocap poses into the world frame as camera poses (the thesis's pose transform node).

Subscribes ``vicon/mav/pose`` (``geometry_msgs/PoseStamped``, or ``TransformStamped`` with
``input_type:=TransformStamped``) and publishes ``mav/pose_ground_truth`` (``PoseStamped``, the
camera pose ``T_world_cam = T_world_mocap · T_mocap_body · T_body_cam`` in ``frame_id``). The two
fixed transforms come from ``transform_file`` (see `feature_localizer.core.mocap_transform`).
A broken message (undecodable, NaN or infinite values, a quaternion not of unit length) is
dropped and counted, never republished; ``/diagnostics`` reports the counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import PoseStamped, TransformStamped
from rclpy.node import Node

from feature_localizer.core.mocap_transform import load_mocap_transform
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.io.pose_cdr import parse_pose_stamped, serialize_pose_stamped, StampedPose
from feature_localizer.io.pose_messages import pose_of_message
from feature_localizer.nodes.health import NodeHealth
from feature_localizer.nodes.node_runner import run_node
from feature_localizer.nodes.parameters import NodeParameters, non_empty, one_of, ParameterSpec
from feature_localizer.nodes.qos import GROUND_TRUTH_QOS, mocap_input_qos, reliability_parameter
from feature_localizer.nodes.readiness import InputsMatched

NODE_NAME = 'position_rotation_transform_node'
INPUT_TYPES = ('PoseStamped', 'TransformStamped')
#: Seconds without a mocap pose before the node reports its input silent.
SILENT_AFTER_S = 2.0
BROKEN = 'broken mocap pose'

PARAMETERS = (
    ParameterSpec('transform_file', '', 'yaml with T_world_mocap (4×4) and optional T_body_cam '
                  '(4×4), or a rotation R (3×3) and translation t (3)', read_only=True,
                  check=non_empty),
    ParameterSpec('input_type', 'PoseStamped', 'message type of the mocap input: '
                  f"{' or '.join(INPUT_TYPES)}", read_only=True, check=one_of(INPUT_TYPES)),
    ParameterSpec('frame_id', 'map', 'frame_id of the published poses (the world frame; '
                  'REP 105: map)', check=non_empty),
    reliability_parameter('input_reliability', 'mocap', 'loses none'),
)


class PositionRotationTransformNode(Node):
    """Republishes each valid mocap pose as a world-frame camera pose."""

    def __init__(self, **options: Any) -> None:
        """Build the node; ``options`` go to rclpy's ``Node`` (`node_container`: cli_args)."""
        super().__init__(NODE_NAME, **options)
        self.parameters = NodeParameters(self, PARAMETERS)
        transform_file = self.parameters['transform_file']
        input_type = self.parameters['input_type']
        qos = mocap_input_qos(self.parameters['input_reliability'])
        self._transform = load_mocap_transform(transform_file)
        self.health = NodeHealth(self)
        self.health.expect('mocap', SILENT_AFTER_S, 'mocap pose on vicon/mav/pose')

        self._publisher = self.create_publisher(PoseStamped, 'mav/pose_ground_truth',
                                                GROUND_TRUTH_QOS)
        if input_type == 'PoseStamped':
            # raw: at mocap rates, decoding into message objects would cost the most
            mocap = self.create_subscription(PoseStamped, 'vicon/mav/pose', self._on_raw_pose,
                                             qos, raw=True)
        else:
            mocap = self.create_subscription(TransformStamped, 'vicon/mav/pose',
                                             self._on_transform, qos)
        InputsMatched(self).watch(mocap)
        self.get_logger().info(
            f'republishing {input_type} poses through {transform_file} in frame '
            f"'{self.parameters['frame_id']}'")

    @property
    def republished(self) -> int:
        """Poses republished so far."""
        return self.health.counter('poses out')

    @property
    def dropped_invalid(self) -> int:
        """Broken mocap poses dropped so far."""
        return self.health.skipped(BROKEN)

    def _on_raw_pose(self, data: bytes) -> None:
        self.health.heard('mocap')
        self.health.count('poses in')
        try:
            pose = parse_pose_stamped(data)
            T_mocap_body = pose.transform()
        except ValueError as err:
            self.health.skip(BROKEN, str(err))
            return
        self._publish(pose.sec, pose.nanosec, T_mocap_body)

    def _on_transform(self, msg: TransformStamped) -> None:
        self.health.heard('mocap')
        self.health.count('poses in')
        try:
            _, T_mocap_body = pose_of_message(msg)
        except ValueError as err:
            self.health.skip(BROKEN, str(err))
            return
        self._publish(msg.header.stamp.sec, msg.header.stamp.nanosec, T_mocap_body)

    def _publish(self, sec: int, nanosec: int, T_mocap_body: RigidTransform) -> None:
        T = self._transform.camera_in_world(T_mocap_body)
        x, y, z = (float(v) for v in T.t)
        qx, qy, qz, qw = (float(v) for v in T.quat_xyzw)
        self._publisher.publish(serialize_pose_stamped(StampedPose(
            sec, nanosec, self.parameters['frame_id'], (x, y, z), (qx, qy, qz, qw))))
        self.health.count('poses out')


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C; exit status 1 on a bad transform file or parameter."""
    return run_node(PositionRotationTransformNode, NODE_NAME, args)
