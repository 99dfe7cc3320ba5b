"""What picture_align_node and extractor_descriptor_evaluator_node share: one `Localizer`.

Subscribes ``image_rect`` (undistorted frames, sensor-data QoS) and ``camera_info_rect`` (their
pinhole model); publishes ``~/stats`` (`FrameStatistics`), ``~/matches`` (the annotated image,
only while someone subscribes;
best-effort QoS) and ``~/footprint`` (``PolygonStamped``: the five footprint
points in map pixels, z = 0). The map comes from ``dataset`` (map.png, map_pose.yaml and
camchain cam1) or from ``map_image`` + ``map_camchain`` (its cam1) + ``map_pose``.

Frames are handed, still serialized, to one worker thread through a one-frame mailbox: when
matching is slower than the camera, the frame waiting in the mailbox is replaced by the newer
one and counted as dropped, so nothing queues up, memory stays flat, and a dropped frame costs
no decoding. ``algorithm`` (and ``max_features``,
``ratio``) can be set while running; an unknown algorithm is refused with the list of known
ones and the old one stays in use.
"""

from __future__ import annotations

from pathlib import Path
import threading
from typing import Any

from geometry_msgs.msg import Point32, PolygonStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.drawing import annotate_localization
from feature_localizer.core.features import create_feature_algorithm, known_algorithms
from feature_localizer.core.localizer import LocalizationResult, Localizer
from feature_localizer.core.map_view import MapView
from feature_localizer.core.matching import MatcherConfig
from feature_localizer.errors import ConfigError, FeatureLocalizerError
from feature_localizer.io.dataset import load_dataset, load_map_files
from feature_localizer.io.image_messages import to_opencv
from feature_localizer.msg import FrameStatistics
from feature_localizer.nodes.conversions import camera_info_to_model, image_message

WARN_PERIOD_S = 5.0
STAGE_FIELDS = ('detect', 'match', 'homography', 'decompose', 'refine', 'total')


class LocalizationNode(Node):
    """Localizes each undistorted frame against the map, in a worker thread."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        read_only = ParameterDescriptor(read_only=True)
        dataset = self.declare_parameter('dataset', '', read_only).value
        map_image = self.declare_parameter('map_image', '', read_only).value
        map_camchain = self.declare_parameter('map_camchain', '', read_only).value
        map_pose = self.declare_parameter('map_pose', '', read_only).value
        self.algorithm_name = self.declare_parameter('algorithm', 'ORB', ParameterDescriptor(
            description=f"feature algorithm: {', '.join(known_algorithms())}")).value
        self.max_features = int(self.declare_parameter('max_features', 2000).value)
        self.ratio = float(self.declare_parameter('ratio', 0.75).value)
        self.map_view = _load_map(dataset, map_image, map_camchain, map_pose)
        self._check_algorithm(self.algorithm_name, self.max_features)

        self.frame_model: CameraModel | None = None
        self.localizer: Localizer | None = None
        self.frames_received = self.frames_processed = self.frames_dropped = 0
        self.frames_skipped = 0
        self._lock = threading.Lock()           # guards the localizer and its settings
        self._mailbox: bytes | None = None
        self._mail = threading.Condition()
        self._stopping = False

        self._stats = self.create_publisher(FrameStatistics, '~/stats', 50)
        # best effort: a slow viewer of the big annotated images must never stall this node
        self._matches = self.create_publisher(Image, '~/matches', qos_profile_sensor_data)
        self._footprint = self.create_publisher(PolygonStamped, '~/footprint', 10)
        self.create_subscription(CameraInfo, 'camera_info_rect', self._on_camera_info,
                                 qos_profile_sensor_data)
        # raw: a frame is deserialized only if the worker takes it, not when it is dropped
        self.create_subscription(Image, 'image_rect', self._on_image, qos_profile_sensor_data,
                                 raw=True)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self._worker = threading.Thread(target=self._work, name='localizer', daemon=True)
        self._worker.start()
        self.get_logger().info(f'localizing against a {self.map_view.camera.width}×'
                               f'{self.map_view.camera.height} map with {self.algorithm_name}')

    # --- subclass interface ---------------------------------------------------------------

    def publish_result(self, header: Header, algorithm: str,
                       result: LocalizationResult) -> None:
        """Publish what this node adds for a frame ``algorithm`` processed (nothing here)."""

    # --- input ------------------------------------------------------------------------------

    def _on_camera_info(self, msg: CameraInfo) -> None:
        try:
            model = camera_info_to_model(msg)
        except ValueError as err:
            self._skip(f'unusable camera_info_rect: {err}')
            return
        if model.is_distorted:
            self._skip('camera_info_rect has distortion: give this node undistorted frames')
            return
        with self._lock:
            if self.frame_model is None or not model.same_as(self.frame_model):
                self.frame_model, self.localizer = model, None

    def _on_image(self, msg: bytes) -> None:
        with self._mail:
            self.frames_received += 1
            if self._mailbox is not None:
                self.frames_dropped += 1
            self._mailbox = msg
            self._mail.notify()

    def _work(self) -> None:
        while True:
            with self._mail:
                while self._mailbox is None and not self._stopping:
                    self._mail.wait()
                if self._stopping:
                    return
                data, self._mailbox = self._mailbox, None
            try:
                self._process(deserialize_message(data, Image))
            except Exception as err:  # noqa: BLE001 - no frame may kill the node
                self._skip(f'{type(err).__name__}: {err}')

    def destroy_node(self) -> None:
        """Stop the worker, then destroy the node."""
        with self._mail:
            self._stopping = True
            self._mail.notify()
        self._worker.join(timeout=10.0)
        super().destroy_node()

    # --- processing -------------------------------------------------------------------------

    def _process(self, msg: Image) -> None:
        try:
            frame = to_opencv(msg)
        except FeatureLocalizerError as err:
            self._skip(str(err))
            return
        with self._lock:
            localizer = self._localizer_for(frame)
            if localizer is None:
                return
            result = localizer.localize(frame)
            algorithm = localizer.algorithm.name
        self.frames_processed += 1
        if not result.localized:
            self.get_logger().warning(f'frame not localized: {result.failure}',
                                      throttle_duration_sec=WARN_PERIOD_S)
        self._stats.publish(self._statistics(msg.header, algorithm, result))
        if result.footprint_xy is not None:
            polygon = PolygonStamped()
            polygon.header = msg.header
            polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0)
                                      for x, y in result.footprint_xy]
            self._footprint.publish(polygon)
        if self._matches.get_subscription_count() > 0:
            self._matches.publish(self._annotated(msg.header, frame, algorithm, result))
        self.publish_result(msg.header, algorithm, result)

    def _localizer_for(self, frame: Any) -> Localizer | None:
        """Return the localizer for the frame model (built on first use); None to skip."""
        if self.frame_model is None:
            self._skip('no camera_info_rect yet')
            return None
        height, width = frame.shape[:2]
        if (width, height) != self.frame_model.size:
            self._skip(f'frame is {width}×{height}, camera_info_rect says '
                       f'{self.frame_model.width}×{self.frame_model.height}')
            return None
        if self.localizer is None:
            self.localizer = Localizer(self.map_view, self.frame_model, self.algorithm_name,
                                       {'max_features': self.max_features},
                                       MatcherConfig(ratio=self.ratio))
        return self.localizer

    def _statistics(self, header: Header, algorithm: str,
                    result: LocalizationResult) -> FrameStatistics:
        stats = FrameStatistics()
        stats.header = header
        stats.algorithm = algorithm
        stats.features_map, stats.features_frame = result.features_map, result.features_frame
        stats.matches, stats.inliers = result.matches_ratio, result.inliers
        stats.inlier_ratio = float(result.inlier_ratio)
        stats.localized, stats.failure = result.localized, result.failure or ''
        for stage in STAGE_FIELDS:
            setattr(stats, f'{stage}_ms', float(result.timings_ms.get(stage, 0.0)))
        stats.frames_dropped, stats.frames_processed = self.frames_dropped, self.frames_processed
        return stats

    def _annotated(self, header: Header, frame: Any, algorithm: str,
                   result: LocalizationResult) -> Image:
        text = [f'{algorithm}: {result.features_frame} / {result.features_map} features, '
                f'{result.matches_ratio} matches, {result.inliers} inliers',
                f"{result.timings_ms.get('total', 0.0):.0f} ms"
                + ('' if result.localized else f' - {result.failure}')]
        canvas = annotate_localization(frame, self.map_view.image, result.matched_frame_xy,
                                       result.matched_map_xy, result.inlier_mask,
                                       result.footprint_xy, text)
        return image_message(canvas, 'bgr8', header)

    def _skip(self, reason: str) -> None:
        self.frames_skipped += 1
        self.get_logger().warning(f'skipped a frame: {reason} ({self.frames_skipped} so far)',
                                  throttle_duration_sec=WARN_PERIOD_S)

    # --- parameters -------------------------------------------------------------------------

    def _check_algorithm(self, name: str, max_features: int) -> None:
        try:
            create_feature_algorithm(name, max_features=max_features)
        except ValueError as err:
            raise ConfigError('<parameters>', 'algorithm', str(err)) from None

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        values = {p.name: p.value for p in parameters}
        name = values.get('algorithm', self.algorithm_name)
        max_features = values.get('max_features', self.max_features)
        if 'ratio' in values and not (isinstance(values['ratio'], float)
                                      and 0 < values['ratio'] <= 1):
            return SetParametersResult(successful=False,
                                       reason=f"ratio must be in (0, 1], got {values['ratio']}")
        if {'algorithm', 'max_features'} & set(values):
            try:
                create_feature_algorithm(name, max_features=max_features)
            except (ValueError, TypeError) as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply(self, parameters: list[Parameter]) -> None:
        values = {p.name: p.value for p in parameters}
        if not {'algorithm', 'max_features', 'ratio'} & set(values):
            return
        with self._lock:
            self.algorithm_name = values.get('algorithm', self.algorithm_name)
            self.max_features = int(values.get('max_features', self.max_features))
            self.ratio = float(values.get('ratio', self.ratio))
            self.localizer = None  # rebuilt, map features included, before the next frame
        self.get_logger().info(f'algorithm {self.algorithm_name} '
                               f'(max_features {self.max_features}, ratio {self.ratio})')


def _load_map(dataset: str, map_image: str, map_camchain: str, map_pose: str) -> MapView:
    if dataset:
        return load_dataset(dataset).map_view()
    if not (map_image and map_camchain and map_pose):
        raise ConfigError('<parameters>', 'dataset', 'give dataset, or all of map_image, '
                          'map_camchain and map_pose')
    return load_map_files(Path(map_image), Path(map_camchain), Path(map_pose))
