"""Message <-> core conversions at the node boundary (the only place that knows both)."""

from __future__ import annotations

from array import array
from typing import Any

from geometry_msgs.msg import Pose, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from feature_localizer.core.calibration_files import camera_from_info_fields, camera_info_fields
from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.fix_velocity import Twist
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.io.image_messages import array_to_image_fields


def rigid_to_pose(T: RigidTransform) -> Pose:
    """Pose message of ``T`` (the pose of its child frame in its parent frame)."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T.t)
    q = T.quat_xyzw
    pose.orientation.x, pose.orientation.y = float(q[0]), float(q[1])
    pose.orientation.z, pose.orientation.w = float(q[2]), float(q[3])
    return pose


def pose_to_rigid(pose: Pose) -> RigidTransform:
    """Transform of a pose message, refusing a broken one (`RigidTransform.from_measured_pose`).

    Raises
    ------
    ValueError
        For a non-finite number or a quaternion not of unit length.

    """
    p, q = pose.position, pose.orientation
    return RigidTransform.from_measured_pose([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])


def pose_with_covariance(T: RigidTransform, covariance: NDArray[np.float64],
                         header: Header) -> PoseWithCovarianceStamped:
    """``PoseWithCovarianceStamped`` of ``T`` and its 6×6 covariance.

    The covariance is `pose_refinement`'s: x, y, z, then rotation about the x, y, z axes of the
    header's frame, row-major, as ``geometry_msgs/PoseWithCovariance`` orders it.
    """
    msg = PoseWithCovarianceStamped()
    msg.header = header
    msg.pose.pose = rigid_to_pose(T)
    msg.pose.covariance = _covariance_field(covariance)
    return msg


def _covariance_field(covariance: NDArray[np.float64]) -> list[float]:
    """Return a 6×6 matrix as the 36 row-major floats of a ROS covariance field."""
    return [float(v) for v in np.asarray(covariance).reshape(36)]


def odometry_message(T: RigidTransform, covariance: NDArray[np.float64], twist: Twist,
                     header: Header, child_frame_id: str) -> Odometry:
    """``nav_msgs/Odometry`` of a fix and the twist since the one before.

    Pose and covariance in the header's frame (as `pose_with_covariance`), the twist in
    ``child_frame_id``'s axes with its covariance.
    """
    msg = Odometry()
    msg.header = header
    msg.child_frame_id = child_frame_id
    msg.pose = pose_with_covariance(T, covariance, header).pose
    linear, angular = msg.twist.twist.linear, msg.twist.twist.angular
    linear.x, linear.y, linear.z = (float(v) for v in twist.linear)
    angular.x, angular.y, angular.z = (float(v) for v in twist.angular)
    msg.twist.covariance = _covariance_field(twist.covariance)
    return msg


def camera_info_to_model(msg: CameraInfo) -> CameraModel:
    """Camera model of a ``sensor_msgs/CameraInfo`` (raises ValueError for unusable ones)."""
    return camera_from_info_fields(msg.width, msg.height, msg.distortion_model, list(msg.d),
                                   list(msg.k), msg.header.frame_id)


def model_to_camera_info(model: CameraModel, header: Header) -> CameraInfo:
    """``sensor_msgs/CameraInfo`` of a camera model (no rectification, P = [K | 0])."""
    fields = camera_info_fields(model)
    msg = CameraInfo()
    msg.header = header
    msg.width, msg.height = fields['width'], fields['height']
    msg.distortion_model = fields['distortion_model']
    msg.d, msg.k, msg.r, msg.p = fields['d'], fields['k'], fields['r'], fields['p']
    return msg


def image_message(pixels: NDArray[Any], encoding: str, header: Header) -> Image:
    """``sensor_msgs/Image`` of an array (``encoding`` as `image_messages.ENCODINGS`)."""
    fields = array_to_image_fields(pixels, encoding)
    msg = Image()
    msg.header = header
    msg.height, msg.width, msg.encoding = fields['height'], fields['width'], encoding
    msg.is_bigendian, msg.step = fields['is_bigendian'], fields['step']
    msg.data = array('B', np.asarray(fields['data']).tobytes())
    return msg
