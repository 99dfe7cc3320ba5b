"""Message <-> core conversions of the node layer, on the real generated message classes."""

import numpy as np
import pytest

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.rigid_transform import RigidTransform

pytestmark = pytest.mark.ros  # needs ROS 2 and the colcon build

RADTAN = CameraModel.pinhole(752, 480, 458.654, 457.296, 367.215, 248.375, 'radtan',
                             [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05], 'cam0')
EQUIDISTANT = CameraModel.pinhole(640, 480, 280.0, 281.0, 321.0, 239.0, 'equidistant',
                                  [0.01, -0.005, 0.002, -0.0004], 'fisheye')


@pytest.mark.parametrize('model', [RADTAN, EQUIDISTANT], ids=['plumb_bob', 'equidistant'])
def test_camera_info_round_trip_keeps_projection(model):
    from std_msgs.msg import Header

    from feature_localizer.nodes.conversions import camera_info_to_model, model_to_camera_info

    header = Header(frame_id=model.name)
    msg = model_to_camera_info(model, header)
    assert msg.distortion_model == ('plumb_bob' if model.distortion_model == 'radtan'
                                    else 'equidistant')
    assert len(msg.p) == 12 and msg.p[0] == model.K[0, 0] and msg.p[11] == 0.0
    back = camera_info_to_model(msg)
    points = [[0.3, -0.2, 1.0], [-0.5, 0.4, 2.0]]
    np.testing.assert_allclose(back.project(points), model.project(points), atol=1e-12)
    assert back.size == model.size and back.name == model.name


def test_camera_info_with_an_unknown_model_is_refused():
    from sensor_msgs.msg import CameraInfo

    from feature_localizer.nodes.conversions import camera_info_to_model

    msg = CameraInfo(width=10, height=10, distortion_model='ocam', k=[1.0, 0, 5, 0, 1, 5, 0, 0, 1])
    with pytest.raises(ValueError, match="unknown distortion model 'ocam'"):
        camera_info_to_model(msg)


def test_pose_messages_round_trip_and_broken_poses_are_refused():
    from geometry_msgs.msg import PoseStamped

    from feature_localizer.io.pose_messages import pose_of_message
    from feature_localizer.nodes.conversions import rigid_to_pose

    T = RigidTransform.from_pose([1.0, -2.0, 3.5], [0.1, 0.2, 0.3, 0.9])
    msg = PoseStamped(pose=rigid_to_pose(T))
    np.testing.assert_allclose(pose_of_message(msg)[1].as_matrix(), T.as_matrix(), atol=1e-12)
    for broken, complaint in ((('w', float('nan')), 'non-finite'), (('w', 1e-300), 'norm'),
                              (('x', 3.0), 'norm')):
        bad = PoseStamped(pose=rigid_to_pose(T))
        setattr(bad.pose.orientation, *broken)
        if broken[0] == 'w' and broken[1] == 1e-300:
            bad.pose.orientation.x = bad.pose.orientation.y = bad.pose.orientation.z = 0.0
        with pytest.raises(ValueError, match=complaint):
            pose_of_message(bad)


@pytest.mark.parametrize('frame_id', ['', 'a', 'mocap', 'abcdefg', 'abcdefgh', 'wörld'])
def test_pose_stamped_cdr_matches_rclpy_serialization_for_every_frame_id_padding(frame_id):
    """Our direct CDR reading/writing of PoseStamped agrees with rclpy's, whatever the padding."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message, serialize_message

    from feature_localizer.io.pose_cdr import parse_pose_stamped, serialize_pose_stamped

    msg = PoseStamped()
    msg.header.frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec = frame_id, 17, 999
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 1.5, -2.0, 3.25
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = 0.1, -0.5, 0.3, 0.8
    pose = parse_pose_stamped(serialize_message(msg))
    assert (pose.sec, pose.nanosec, pose.frame_id) == (17, 999, frame_id)
    assert pose.position == (1.5, -2.0, 3.25) and pose.orientation == (0.1, -0.5, 0.3, 0.8)
    assert deserialize_message(serialize_pose_stamped(pose), PoseStamped) == msg
    with pytest.raises(ValueError, match='malformed'):
        parse_pose_stamped(serialize_message(msg)[:30])
