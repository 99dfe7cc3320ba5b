"""Build the messages a bag holds, as instances of one `rosbags` type store's classes.

ROS 1 and ROS 2 spell some messages differently (``Header.seq``, ``CameraInfo.D`` against
``d``); the builder hides that, so a writer of either format takes the same calls.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.typesys.store import Typestore

from feature_localizer.core.calibration_files import camera_info_fields
from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.io.image_messages import array_to_compressed_fields, array_to_image_fields

NS_PER_S = 1_000_000_000


class MessageBuilder:
    """Messages of the types a flight's bag holds, for ``typestore``."""

    def __init__(self, typestore: Typestore) -> None:
        self.types = typestore.types
        self._has_seq = 'seq' in _field_names(typestore, 'std_msgs/msg/Header')
        self._upper_case_info = 'K' in _field_names(typestore, 'sensor_msgs/msg/CameraInfo')
        self._seq = 0
        self._range_has_variance = 'variance' in _field_names(typestore, 'sensor_msgs/msg/Range')

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        """``std_msgs/Header`` (ROS 1 headers count ``seq`` up from 0 per builder)."""
        stamp = self.types['builtin_interfaces/msg/Time'](sec=stamp_ns // NS_PER_S,
                                                          nanosec=stamp_ns % NS_PER_S)
        if self._has_seq:
            self._seq += 1
            return self.types['std_msgs/msg/Header'](seq=self._seq - 1, stamp=stamp,
                                                     frame_id=frame_id)
        return self.types['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)

    def image(self, stamp_ns: int, frame_id: str, array: NDArray[Any], encoding: str) -> Any:
        """``sensor_msgs/Image`` holding ``array`` in ``encoding`` (mono8, rgb8, ...)."""
        return self.types['sensor_msgs/msg/Image'](
            header=self.header(stamp_ns, frame_id), **array_to_image_fields(array, encoding))

    def compressed_image(self, stamp_ns: int, frame_id: str, array: NDArray[Any],
                         image_format: str = 'png') -> Any:
        """``sensor_msgs/CompressedImage`` of a grey or BGR array."""
        return self.types['sensor_msgs/msg/CompressedImage'](
            header=self.header(stamp_ns, frame_id),
            **array_to_compressed_fields(array, image_format))

    def camera_info(self, stamp_ns: int, frame_id: str, model: CameraModel) -> Any:
        """``sensor_msgs/CameraInfo`` of a camera model (no rectification, ``P = [K | 0]``)."""
        fields = camera_info_fields(model)
        matrices = {key: np.asarray(fields[key], dtype=np.float64) for key in 'dkrp'}
        if self._upper_case_info:
            matrices = {key.upper(): value for key, value in matrices.items()}
        roi = self.types['sensor_msgs/msg/RegionOfInterest'](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        return self.types['sensor_msgs/msg/CameraInfo'](
            header=self.header(stamp_ns, frame_id), height=fields['height'],
            width=fields['width'], distortion_model=fields['distortion_model'], binning_x=0,
            binning_y=0, roi=roi, **matrices)

    def pose_stamped(self, stamp_ns: int, frame_id: str, T: RigidTransform) -> Any:
        """``geometry_msgs/PoseStamped`` of a rigid transform."""
        x, y, z = (float(v) for v in T.t)
        return self.types['geometry_msgs/msg/PoseStamped'](
            header=self.header(stamp_ns, frame_id),
            pose=self.types['geometry_msgs/msg/Pose'](
                position=self.types['geometry_msgs/msg/Point'](x=x, y=y, z=z),
                orientation=self._quaternion(T)))

    def transform_stamped(self, stamp_ns: int, frame_id: str, child_frame_id: str,
                          T: RigidTransform) -> Any:
        """``geometry_msgs/TransformStamped`` of a rigid transform."""
        x, y, z = (float(v) for v in T.t)
        return self.types['geometry_msgs/msg/TransformStamped'](
            header=self.header(stamp_ns, frame_id), child_frame_id=child_frame_id,
            transform=self.types['geometry_msgs/msg/Transform'](
                translation=self.types['geometry_msgs/msg/Vector3'](x=x, y=y, z=z),
                rotation=self._quaternion(T)))

    def imu(self, stamp_ns: int, frame_id: str, quat_xyzw: Any,
            orientation_variance: float) -> Any:
        """``sensor_msgs/Imu`` with an orientation only (rates and acceleration unknown).

        As REP 145 says: ``-1`` in the first element of a covariance marks what is not given.
        """
        qx, qy, qz, qw = (float(v) for v in quat_xyzw)
        unknown = np.zeros(9)
        unknown[0] = -1.0
        vector = self.types['geometry_msgs/msg/Vector3']
        return self.types['sensor_msgs/msg/Imu'](
            header=self.header(stamp_ns, frame_id),
            orientation=self.types['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw),
            orientation_covariance=np.diag([orientation_variance] * 3).ravel(),
            angular_velocity=vector(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=unknown,
            linear_acceleration=vector(x=0.0, y=0.0, z=0.0),
            linear_acceleration_covariance=unknown.copy())

    def range(self, stamp_ns: int, frame_id: str, distance_m: float, min_range_m: float,
              max_range_m: float, field_of_view_rad: float = 0.05) -> Any:
        """``sensor_msgs/Range`` of an infrared / laser rangefinder."""
        extra = {'variance': 0.0} if self._range_has_variance else {}
        return self.types['sensor_msgs/msg/Range'](
            header=self.header(stamp_ns, frame_id), radiation_type=1,
            field_of_view=float(field_of_view_rad), min_range=float(min_range_m),
            max_range=float(max_range_m), range=float(distance_m), **extra)

    def _quaternion(self, T: RigidTransform) -> Any:
        qx, qy, qz, qw = (float(v) for v in T.quat_xyzw)
        return self.types['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw)


def _field_names(typestore: Typestore, msgtype: str) -> set[str]:
    return {name for name, _ in typestore.fielddefs[msgtype][1]}
