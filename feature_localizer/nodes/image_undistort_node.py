"""Undistorts the MAV camera stream (Kalibr radtan / equidistant, or the incoming CameraInfo).

Subscribes ``image_raw`` (``sensor_msgs/Image``, or ``sensor_msgs/CompressedImage`` with
``input_type:=CompressedImage``; sensor-data QoS) and, without a ``camchain_file``,
``camera_info``; publishes ``image_rect`` (an ``Image``: the input's encoding for grey and
RGB/BGR frames; ``mono8``/``bgr8``/``mono16``/``bgr16`` for compressed, Bayer and YUV frames,
which are converted before they are resampled: `image_messages.resamplable_pixels`) and
``camera_info_rect`` (the undistorted pinhole model), and for each frame a ``FrameTiming``
(stage ``undistort``: when it went out, wall time) on ``/frame_timing``, just before the frame.

Parameters: ``camchain_file`` (read-only; Kalibr camchain, or '' to use ``camera_info``),
``camera`` (read-only; camchain entry, default cam0), ``input_type`` (read-only),
``policy`` (live: ``keep`` the input's K, or ``optimal`` for OpenCV's optimal new camera
matrix), ``alpha`` (live, 0..1: with ``optimal``, 0 keeps only valid pixels, 1 keeps every input
pixel). The remap tables are built once per camera model and policy. A frame whose size is not
the calibration's, or that does not decode, is skipped and counted on ``/diagnostics``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from feature_localizer.core.calibration_files import load_camera
from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.undistortion import OUTPUT_POLICIES, Undistorter
from feature_localizer.errors import FeatureLocalizerError
from feature_localizer.io.image_messages import resamplable_pixels
from feature_localizer.msg import FrameTiming
from feature_localizer.nodes import frame_timing
from feature_localizer.nodes.conversions import (
    camera_info_to_model,
    image_message,
    model_to_camera_info,
)
from feature_localizer.nodes.health import NodeHealth
from feature_localizer.nodes.node_runner import run_node
from feature_localizer.nodes.parameters import NodeParameters, non_empty, one_of, ParameterSpec
from feature_localizer.nodes.qos import image_input_qos, reliability_parameter
from feature_localizer.nodes.readiness import InputsMatched

NODE_NAME = 'image_undistort_node'
INPUT_TYPES = ('Image', 'CompressedImage')
#: Seconds without a frame before the node reports its input silent.
SILENT_AFTER_S = 3.0

PARAMETERS = (
    ParameterSpec('camchain_file', '', "Kalibr camchain of the camera ('' to take the model "
                  'from camera_info)', read_only=True),
    ParameterSpec('camera', 'cam0', 'entry of the camchain', read_only=True, check=non_empty),
    ParameterSpec('input_type', 'Image', f"message type of image_raw: {' or '.join(INPUT_TYPES)}",
                  read_only=True, check=one_of(INPUT_TYPES)),
    ParameterSpec('policy', 'keep', f"output intrinsics: {' or '.join(OUTPUT_POLICIES)}",
                  check=one_of(OUTPUT_POLICIES)),
    ParameterSpec('alpha', 0.0, 'with policy optimal: 0 keeps only valid pixels, 1 every input '
                  'pixel', low=0.0, high=1.0),
    reliability_parameter('image_reliability', 'image_raw',
                          'every frame sent is undistorted, as a paced replay needs'),
)


class ImageUndistortNode(Node):
    """Republishes every frame undistorted, with the matching CameraInfo."""

    def __init__(self, **options: Any) -> None:
        """Build the node; ``options`` go to rclpy's ``Node`` (`node_container`: cli_args)."""
        super().__init__(NODE_NAME, **options)
        self.parameters = NodeParameters(self, PARAMETERS, self._apply)
        camchain, camera = self.parameters['camchain_file'], self.parameters['camera']
        self.health = NodeHealth(self)
        self.health.expect('frames', SILENT_AFTER_S, 'frame on image_raw')
        self.model: CameraModel | None = None
        self.undistorter: Undistorter | None = None
        inputs = InputsMatched(self)
        if camchain:
            self._set_model(load_camera(Path(camchain), camera))
        else:
            inputs.watch(self.create_subscription(CameraInfo, 'camera_info',
                                                  self._on_camera_info, qos_profile_sensor_data))
        self._image_out = self.create_publisher(Image, 'image_rect', 10)
        self._info_out = self.create_publisher(CameraInfo, 'camera_info_rect', 10)
        self._timing_out = self.create_publisher(FrameTiming, frame_timing.TOPIC,
                                                 frame_timing.QOS)
        compressed = self.parameters['input_type'] == 'CompressedImage'
        inputs.watch(self.create_subscription(
            CompressedImage if compressed else Image, 'image_raw', self._on_image,
            image_input_qos(self.parameters['image_reliability'])))

    @property
    def undistorted(self) -> int:
        """Frames republished so far."""
        return self.health.counter('frames out')

    def _set_model(self, model: CameraModel) -> None:
        self.model = model
        self.undistorter = Undistorter(model, self.parameters['policy'],
                                       self.parameters['alpha'])

    def _on_camera_info(self, msg: CameraInfo) -> None:
        try:
            model = camera_info_to_model(msg)
        except ValueError as err:
            self.health.skip('unusable camera_info', str(err))
            return
        if self.model is None or not model.same_as(self.model):
            self._set_model(model)
            self.get_logger().info(f'camera model from camera_info: {model.width}×'
                                   f'{model.height}, {model.distortion_model}')

    def _on_image(self, msg: Any) -> None:
        self.health.heard('frames')
        self.health.count('frames in')
        if self.undistorter is None:
            self.health.skip('no camera model yet', 'waiting for camera_info')
            return
        try:
            pixels, encoding = resamplable_pixels(msg)
        except FeatureLocalizerError as err:
            self.health.skip('undecodable frame', str(err))
            return
        height, width = pixels.shape[:2]
        if (width, height) != self.undistorter.input.size:
            self.health.skip('wrong frame size', f'frame is {width}×{height}, the calibration '
                             f'{self.undistorter.input.width}×{self.undistorter.input.height}')
            return
        rectified = self.undistorter.undistort_image(pixels)
        out = image_message(rectified, encoding, msg.header)
        # the timing first: on the wire before the frame, it is there when the frame is done
        # downstream (sent after it, it came too late for 15 of 39 frames on a busy machine)
        self._timing_out.publish(frame_timing.timing_message(msg.header, 'undistort'))
        self._image_out.publish(out)
        self._info_out.publish(model_to_camera_info(self.undistorter.output, msg.header))
        self.health.count('frames out')

    def _apply(self, changed: dict[str, Any]) -> None:
        if self.model is not None and {'policy', 'alpha'} & set(changed):
            self._set_model(self.model)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C; exit status 1 on a bad camchain or parameter."""
    return run_node(ImageUndistortNode, NODE_NAME, args)
