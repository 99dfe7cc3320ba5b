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


def test_a_serialized_frame_gives_its_stamp_and_the_stages_their_latencies():
    import math

    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image

    from feature_localizer.nodes import frame_timing

    image = Image()
    image.header.stamp.sec, image.header.stamp.nanosec = 1700000123, 456789
    image.height, image.width, image.encoding, image.step = 2, 2, 'mono8', 2
    image.data = bytes(4)
    stamp = frame_timing.serialized_stamp(serialize_message(image))
    assert stamp is not None and (stamp.sec, stamp.nanosec) == (1700000123, 456789)
    assert frame_timing.serialized_stamp(b'\x00\x01') is None  # too short
    assert frame_timing.serialized_stamp(b'\x07' * 16) is None  # not plain CDR

    timings = frame_timing.FrameTimings()
    for stage, wall in (('replay', 1_000_000_000), ('undistort', 1_004_000_000),
                        ('unknown', 1_005_000_000)):
        msg = frame_timing.timing_message(image.header, stage)
        msg.wall.sec, msg.wall.nanosec = divmod(wall, 10**9)
        timings.add(msg)
    walls = timings.of(image.header.stamp)
    assert walls == {'replay': 1_000_000_000, 'undistort': 1_004_000_000}
    moments = frame_timing.FrameMoments(received_ns=1_005_000_000, taken_ns=1_007_000_000)
    fields = frame_timing.latency_fields(walls, moments, published_ns=1_027_000_000)
    assert fields == {'undistort_ms': 4.0, 'delivery_ms': 1.0, 'queue_ms': 2.0,
                      'processing_ms': 20.0, 'latency_ms': 27.0}
    # undistorted in this node: the replay's timing alone, and the node's own undistortion
    here = frame_timing.FrameMoments(1_001_000_000, 1_001_000_000, undistorted_here_ms=3.0)
    fields = frame_timing.latency_fields({'replay': 1_000_000_000}, here, 1_021_000_000)
    assert fields['undistort_ms'] == 3.0 and fields['delivery_ms'] == 1.0
    assert fields['latency_ms'] == 21.0
    # no replay timing (a live camera): what needs it is unknown, the rest is measured
    fields = frame_timing.latency_fields({}, moments, 1_027_000_000)
    assert math.isnan(fields['latency_ms']) and math.isnan(fields['undistort_ms'])
    assert fields['queue_ms'] == 2.0
    for k in range(frame_timing.KEPT_FRAMES + 5):  # only the newest frames are kept
        image.header.stamp.sec = k
        timings.add(frame_timing.timing_message(image.header, 'replay'))
    image.header.stamp.sec = 0
    assert timings.of(image.header.stamp) == {}


def test_a_message_nobody_hears_is_not_built_and_one_heard_arrives(ros_context, spin_until):
    import rclpy
    from std_msgs.msg import String

    from feature_localizer.nodes.publishing import publish_if_heard

    node = rclpy.create_node('publishing_test', context=ros_context)
    publisher = node.create_publisher(String, 'heard_or_not', 10)
    built: list[str] = []

    def build(text: str) -> String:
        built.append(text)
        return String(data=text)

    assert not publish_if_heard(publisher, build, 'alone') and built == []
    received: list[str] = []
    node.create_subscription(String, 'heard_or_not', lambda m: received.append(m.data), 10)
    assert spin_until([node], lambda: publisher.get_subscription_count() == 1)
    assert publish_if_heard(publisher, build, 'heard') and built == ['heard']
    assert spin_until([node], lambda: received == ['heard'])
