"""Camera frustums for RViz: the map camera, the estimated MAV camera, the ground-truth camera.

Publishes ``~/frustums`` (``visualization_msgs/MarkerArray``, frame ``world_frame``) at
``rate_hz`` when something changed: each camera's viewing pyramid down to the ground
(`footprint.frustum_segments`) in its colour — map camera blue, estimated MAV camera green,
ground truth red — and the estimated path (the last ``path_length`` positions, green line
strip). Inputs: ``estimated_pose``
(``PoseStamped``, the evaluator's ``~/pose``; remap it) and ``mav/pose_ground_truth``. The map
camera and both camera models come from ``dataset`` (camchain cam1 and cam0, undistorted). A
broken pose (NaN, a quaternion not of unit length) is dropped and counted on ``/diagnostics``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import Point, PoseStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.footprint import frustum_segments
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.io.dataset import load_dataset
from feature_localizer.io.pose_cdr import parse_pose_stamped
from feature_localizer.io.pose_messages import pose_of_message
from feature_localizer.nodes.health import NodeHealth
from feature_localizer.nodes.node_runner import run_node
from feature_localizer.nodes.parameters import (
    NodeParameters,
    non_empty,
    ParameterSpec,
    positive,
)

NODE_NAME = 'camera_visualisation_node'
COLOURS = {'map_camera': (0.2, 0.4, 1.0), 'estimated': (0.1, 0.9, 0.2),
           'ground_truth': (1.0, 0.2, 0.2)}
BROKEN = 'broken pose'
#: Seconds without an input before the node reports it silent.
SILENT_AFTER_S = 5.0

PARAMETERS = (
    ParameterSpec('dataset', '', 'dataset folder (map camera, its pose and the MAV camera)',
                  read_only=True, check=non_empty),
    ParameterSpec('world_frame', 'map', 'frame_id of the markers (REP 105: map)',
                  read_only=True, check=non_empty),
    ParameterSpec('rate_hz', 10.0, 'marker updates per second', read_only=True, low=0.0,
                  high=1000.0, check=positive),
    ParameterSpec('path_length', 2000, 'estimated positions kept for the path', read_only=True,
                  low=1, high=1_000_000),
)


class CameraVisualisationNode(Node):
    """Draws the three cameras and the estimated path."""

    def __init__(self, **options: Any) -> None:
        """Build the node; ``options`` go to rclpy's ``Node`` (`node_container`: cli_args)."""
        super().__init__(NODE_NAME, **options)
        parameters = NodeParameters(self, PARAMETERS)
        self.world_frame = parameters['world_frame']
        self.path_length = parameters['path_length']
        folder = load_dataset(parameters['dataset'])
        self.health = NodeHealth(self)
        self.health.expect('truth', SILENT_AFTER_S, 'ground truth on mav/pose_ground_truth')
        self.health.expect('estimate', SILENT_AFTER_S, 'estimated pose on estimated_pose')
        self.map_camera = folder.cameras['cam1'].model
        self.mav_camera = folder.camera
        self.poses: dict[str, RigidTransform | None] = {
            'map_camera': folder.map_pose, 'estimated': None, 'ground_truth': None}
        #: The estimated path as marker points, kept built: a long path costs nothing per tick.
        self.path: deque[Point] = deque(maxlen=self.path_length)
        self._changed = True
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._truth: bytes | None = None
        self._markers = self.create_publisher(MarkerArray, '~/frustums', reliable)
        self.create_subscription(PoseStamped, 'estimated_pose', self._on_estimate, reliable)
        self.create_subscription(PoseStamped, 'mav/pose_ground_truth', self._on_truth, reliable,
                                 raw=True)
        self.create_timer(1.0 / parameters['rate_hz'], self._publish)
        self.published = 0

    def _on_estimate(self, msg: PoseStamped) -> None:
        self.health.heard('estimate')
        self.health.count('estimated poses in')
        try:
            _, self.poses['estimated'] = pose_of_message(msg)
        except ValueError as err:
            self.health.skip(BROKEN, f'estimated_pose: {err}')
            return
        self.path.append(msg.pose.position)
        self._changed = True

    def _on_truth(self, data: bytes) -> None:
        self.health.heard('truth')
        self._truth = data  # decoded at the next tick only: truth comes at the mocap rate
        self._changed = True

    def _publish(self) -> None:
        if not self._changed:
            return
        self._changed = False
        if self._truth is not None:
            try:
                self.poses['ground_truth'] = parse_pose_stamped(self._truth).transform()
            except ValueError as err:
                self.health.skip(BROKEN, f'mav/pose_ground_truth: {err}')
            self._truth = None
        markers = MarkerArray()
        for index, (name, T) in enumerate(self.poses.items()):
            if T is None:
                continue
            camera = self.map_camera if name == 'map_camera' else self.mav_camera
            markers.markers.append(self._frustum(index, name, camera, T))
        if len(self.path) > 1:
            markers.markers.append(self._path())
        if markers.markers:
            self._markers.publish(markers)
            self.published += 1

    def _marker(self, index: int, name: str, kind: int) -> Marker:
        marker = Marker()
        marker.header.frame_id = self.world_frame
        marker.header.stamp = self.get_clock().now().to_msg()
        marker.ns, marker.id, marker.type, marker.action = name, index, kind, Marker.ADD
        marker.pose.orientation.w = 1.0
        marker.scale.x = 0.01
        r, g, b = COLOURS['estimated' if name == 'path' else name]
        marker.color = ColorRGBA(r=r, g=g, b=b, a=1.0)
        return marker

    def _frustum(self, index: int, name: str, camera: CameraModel,
                 T: RigidTransform) -> Marker:
        marker = self._marker(index, name, Marker.LINE_LIST)
        for start, end in frustum_segments(camera.K, camera.width, camera.height, T):
            marker.points.extend([_point(start), _point(end)])
        return marker

    def _path(self) -> Marker:
        marker = self._marker(len(self.poses), 'path', Marker.LINE_STRIP)
        marker.points = list(self.path)
        return marker


def _point(xyz: Sequence[float]) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C; exit status 1 on a missing dataset."""
    return run_node(CameraVisualisationNode, NODE_NAME, args)
