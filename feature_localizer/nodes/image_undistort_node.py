"""Undistorts the MAV camera stream (Kalibr radtan / equidistant, or the incoming CameraInfo).

Subscribes ``image_raw`` (``sensor_msgs/Image``, sensor-data QoS) and, without a
``camchain_file``, ``camera_info``; publishes ``image_rect`` (same encoding) and
``camera_info_rect`` (the undistorted pinhole model, no distortion).

Parameters: ``camchain_file`` (read-only; Kalibr camchain, or '' to use ``camera_info``),
``camera`` (read-only; camchain entry, default cam0), ``policy`` (live: ``keep`` the input's K,
or ``optimal`` for OpenCV's optimal new camera matrix), ``alpha`` (live, 0..1: with
``optimal``, 0 keeps only valid pixels, 1 keeps every input pixel). The remap tables are built
once per camera model and policy. A frame whose size is not the calibration's, or of an
unknown encoding, is skipped, counted and warned about (throttled).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image

from feature_localizer.core.calibration_files import load_camchain
from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.undistortion import OUTPUT_POLICIES, Undistorter
from feature_localizer.errors import ConfigError, FeatureLocalizerError
from feature_localizer.io.image_messages import image_to_array
from feature_localizer.nodes.conversions import (
    camera_info_to_model,
    image_message,
    model_to_camera_info,
)
from feature_localizer.nodes.node_runner import run_node

NODE_NAME = 'image_undistort_node'
WARN_PERIOD_S = 5.0


class ImageUndistortNode(Node):
    """Republishes every frame undistorted, with the matching CameraInfo."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        read_only = ParameterDescriptor(read_only=True)
        camchain = self.declare_parameter('camchain_file', '', read_only).value
        camera = self.declare_parameter('camera', 'cam0', read_only).value
        self.policy = self.declare_parameter('policy', 'keep', ParameterDescriptor(
            description=f"output intrinsics: {' or '.join(OUTPUT_POLICIES)}")).value
        self.alpha = float(self.declare_parameter('alpha', 0.0).value)
        if self.policy not in OUTPUT_POLICIES:
            raise ConfigError('<parameters>', 'policy', f"'{self.policy}' is not one of "
                              f"{', '.join(OUTPUT_POLICIES)}")
        self.model: CameraModel | None = None
        self.undistorter: Undistorter | None = None
        if camchain:
            cameras = load_camchain(Path(camchain))
            if camera not in cameras:
                raise ConfigError(camchain, camera, f"missing; the file has {', '.join(cameras)}")
            self._set_model(cameras[camera].model)
        else:
            self.create_subscription(CameraInfo, 'camera_info', self._on_camera_info,
                                     qos_profile_sensor_data)
        self.undistorted = 0
        self.skipped = 0
        self._image_out = self.create_publisher(Image, 'image_rect', 10)
        self._info_out = self.create_publisher(CameraInfo, 'camera_info_rect', 10)
        self.create_subscription(Image, 'image_raw', self._on_image, qos_profile_sensor_data)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)

    def _set_model(self, model: CameraModel) -> None:
        self.model = model
        self.undistorter = Undistorter(model, self.policy, self.alpha)

    def _on_camera_info(self, msg: CameraInfo) -> None:
        try:
            model = camera_info_to_model(msg)
        except ValueError as err:
            self._skip(f'unusable camera_info: {err}')
            return
        if self.model is None or not model.same_as(self.model):
            self._set_model(model)
            self.get_logger().info(f'camera model from camera_info: {model.width}×'
                                   f'{model.height}, {model.distortion_model}')

    def _on_image(self, msg: Image) -> None:
        if self.undistorter is None:
            self._skip('no camera model yet (waiting for camera_info)')
            return
        if (msg.width, msg.height) != self.undistorter.input.size:
            self._skip(f'frame is {msg.width}×{msg.height}, the calibration '
                       f'{self.undistorter.input.width}×{self.undistorter.input.height}')
            return
        try:
            pixels = image_to_array(msg)
        except FeatureLocalizerError as err:
            self._skip(str(err))
            return
        rectified = self.undistorter.undistort_image(pixels)
        self._image_out.publish(image_message(rectified, msg.encoding, msg.header))
        self._info_out.publish(model_to_camera_info(self.undistorter.output, msg.header))
        self.undistorted += 1

    def _skip(self, reason: str) -> None:
        self.skipped += 1
        self.get_logger().warning(f'skipped a frame: {reason} ({self.skipped} skipped so far)',
                                  throttle_duration_sec=WARN_PERIOD_S)

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == 'policy' and parameter.value not in OUTPUT_POLICIES:
                return SetParametersResult(successful=False, reason=(
                    f"policy '{parameter.value}' is not one of {', '.join(OUTPUT_POLICIES)}"))
            if parameter.name == 'alpha' and not (
                    isinstance(parameter.value, (int, float)) and 0 <= parameter.value <= 1):
                return SetParametersResult(successful=False,
                                           reason=f'alpha must be in [0, 1], got '
                                                  f'{parameter.value}')
        return SetParametersResult(successful=True)

    def _apply(self, parameters: list[Parameter]) -> None:
        for parameter in parameters:
            if parameter.name == 'policy':
                self.policy = parameter.value
            elif parameter.name == 'alpha':
                self.alpha = float(parameter.value)
        if self.model is not None:
            self._set_model(self.model)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C; exit status 1 on a bad camchain or parameter."""
    return run_node(ImageUndistortNode, NODE_NAME, args)
