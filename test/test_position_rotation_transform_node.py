"""position_rotation_transform_node as a real process on DDS: numbers, NaN drops, parameters."""

import math
from pathlib import Path
import signal

from conftest import installed_executable, parameter_client
import pytest

pytestmark = pytest.mark.ros  # needs ROS 2 and the colcon build

REPO = Path(__file__).resolve().parents[1]
NODE = 'position_rotation_transform_node'
MOCAP_YAML = REPO / 'config' / 'mocap.yaml'


def rotate(q, v):
    """Rotate vector v by quaternion q = (x, y, z, w): v + 2w(u×v) + 2u×(u×v)."""
    x, y, z, w = q
    u = (x, y, z)

    def cross(a, b):
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

    uv = cross(u, v)
    uuv = cross(u, uv)
    return tuple(v[i] + 2 * w * uv[i] + 2 * uuv[i] for i in range(3))


@pytest.fixture
def graph(ros_context, start_process):
    """Start the node under test in its own process, and a test node to talk to it."""
    import rclpy

    def start(*ros_args: str):
        process = start_process(installed_executable(NODE), '--ros-args', *ros_args)
        node = rclpy.create_node('transform_node_test', context=ros_context)
        return process, node

    return start


def make_pose(stamp_sec, position, quat_xyzw):
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.frame_id = 'mocap'
    msg.header.stamp.sec = stamp_sec
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = position
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quat_xyzw
    return msg


def connect(node, spin_until, input_type):
    from geometry_msgs.msg import PoseStamped

    received = []
    publisher = node.create_publisher(input_type, 'vicon/mav/pose', 10)
    node.create_subscription(PoseStamped, 'mav/pose_ground_truth', received.append, 10)
    assert spin_until([node], lambda: publisher.get_subscription_count() > 0
                      and node.count_publishers('mav/pose_ground_truth') > 0)
    return publisher, received


def publish_until(node, spin_until, publisher, messages, done):
    """Publish the messages again and again (best-effort input) until `done()` holds."""
    def publish_and_check():
        if not done():
            for msg in messages:
                publisher.publish(msg)
        return done()

    assert spin_until([node], publish_and_check)


YAW_30 = (0.0, 0.0, math.sin(math.radians(15)), math.cos(math.radians(15)))


def check_expected_camera_pose(msg):
    # T_world_cam = T_world_mocap · T_mocap_body · T_body_cam with config/mocap.yaml, worked by
    # hand: body at (1, 2, 3) yawed 30°, camera 5 cm below it -> mocap (1, 2, 2.95); a 90° yaw and
    # (1.5, 0.2, 0) into the world -> (-2 + 1.5, 1 + 0.2, 2.95).
    p = msg.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((-0.5, 1.2, 2.95), abs=1e-9)
    q = msg.pose.orientation
    quat = (q.x, q.y, q.z, q.w)
    assert math.fsum(c * c for c in quat) == pytest.approx(1.0, abs=1e-12)
    # optical axis straight down; image x axis along world (sin 120°, -cos 120°, 0)
    assert rotate(quat, (0, 0, 1)) == pytest.approx((0, 0, -1), abs=1e-9)
    assert rotate(quat, (1, 0, 0)) == pytest.approx(
        (math.sin(math.radians(120)), -math.cos(math.radians(120)), 0), abs=1e-9)
    assert msg.header.frame_id == 'map'  # REP 105's name of the world frame


def skips_reported(diagnostics, kind):
    """The newest count of skips of ``kind`` on /diagnostics (0 before any)."""
    for array in reversed(diagnostics):
        for status in array.status:
            for pair in status.values:
                if pair.key == f'skipped ({kind})':
                    return int(pair.value)
    return 0


@pytest.mark.parametrize('input_type', ['PoseStamped', 'TransformStamped'])
def test_broken_mocap_poses_are_dropped_and_counted_and_the_node_lives_on(graph, spin_until,
                                                                          input_type):
    """NaN, a zero, a 1e-300 and a far-from-unit quaternion: none republished, none fatal."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, TransformStamped

    kind = PoseStamped if input_type == 'PoseStamped' else TransformStamped
    process, node = graph('-p', f'transform_file:={MOCAP_YAML}', '-p',
                          f'input_type:={input_type}')
    publisher, received = connect(node, spin_until, kind)
    diagnostics = []
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    broken = [make_pose(1, (math.nan, 2.0, 3.0), YAW_30),
              make_pose(3, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 0.0)),
              make_pose(4, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1e-300)),
              make_pose(6, (1.0, 2.0, 3.0), (0.0, 0.0, 3.0, 0.0)),
              make_pose(7, (1.0, 2.0, math.inf), YAW_30)]
    good = make_pose(2, (1.0, 2.0, 3.0), YAW_30)
    messages = [m if kind is PoseStamped else as_transform(m) for m in [*broken, good]]
    publish_until(node, spin_until, publisher, messages,
                  lambda: any(m.header.stamp.sec == 2 for m in received)
                  and skips_reported(diagnostics, 'broken mocap pose') >= len(broken))

    assert {m.header.stamp.sec for m in received} == {2}
    check_expected_camera_pose(received[0])
    assert process.process.poll() is None  # alive after every broken pose
    process.process.send_signal(signal.SIGINT)
    assert process.wait() == 0
    _, stderr = process.output()  # complete: the process has ended
    assert 'skipped (broken mocap pose)' in stderr and 'Traceback' not in stderr


def as_transform(pose):
    from geometry_msgs.msg import TransformStamped

    msg = TransformStamped()
    msg.header = pose.header
    p = pose.pose.position
    msg.transform.translation.x, msg.transform.translation.y = p.x, p.y
    msg.transform.translation.z = p.z
    msg.transform.rotation = pose.pose.orientation
    return msg


def test_transform_stamped_input_gives_the_same_camera_pose(graph, spin_until):
    from geometry_msgs.msg import TransformStamped

    _, node = graph('-p', f'transform_file:={MOCAP_YAML}', '-p', 'input_type:=TransformStamped')
    publisher, received = connect(node, spin_until, TransformStamped)
    msg = TransformStamped()
    msg.header.stamp.sec = 7
    msg.transform.translation.x, msg.transform.translation.y = 1.0, 2.0
    msg.transform.translation.z = 3.0
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = YAW_30
    publish_until(node, spin_until, publisher, [msg], lambda: bool(received))
    assert received[0].header.stamp.sec == 7
    check_expected_camera_pose(received[0])


def test_frame_id_changes_live_and_an_empty_one_is_refused(graph, spin_until):
    from geometry_msgs.msg import PoseStamped
    from rclpy.parameter import Parameter

    _, node = graph('-p', f'transform_file:={MOCAP_YAML}')
    publisher, received = connect(node, spin_until, PoseStamped)
    client = parameter_client(node, NODE, spin_until)

    def set_frame(value):
        future = client.set_parameters([Parameter('frame_id', value=value)])
        assert spin_until([node], future.done)
        return future.result().results[0]

    refused = set_frame('')
    assert not refused.successful and 'frame_id must not be empty' in refused.reason
    read_only = client.set_parameters([Parameter('transform_file', value='/elsewhere.yaml')])
    assert spin_until([node], read_only.done)
    assert not read_only.result().results[0].successful

    good = make_pose(5, (1.0, 2.0, 3.0), YAW_30)
    publish_until(node, spin_until, publisher, [good], lambda: bool(received))
    assert received[-1].header.frame_id == 'map'  # the refused value left the old one

    assert set_frame('world').successful
    publish_until(node, spin_until, publisher, [good],
                  lambda: received[-1].header.frame_id == 'world')


@pytest.mark.parametrize(('content', 'key'), [
    ('topic: /vicon/mav/pose\n', "key 'T_world_mocap': missing"),
    ('R: [[1, 0, 0], [0, 1, 0]]\nt: [0, 0, 0]\n', "key 'R': expected shape 3×3, got 2×3"),
    (None, 'cannot read'),
])
def test_bad_transform_file_exits_non_zero_naming_file_and_key(tmp_path, start_process, content,
                                                                key):
    path = tmp_path / 'transform.yaml'
    if content is not None:
        path.write_text(content)
    process = start_process(installed_executable(NODE), '--ros-args', '-p',
                            f'transform_file:={path}')
    assert process.wait() == 1
    _, stderr = process.output()
    assert f'{path}: ' in stderr and key in stderr
    assert 'Traceback' not in stderr


def test_missing_transform_file_parameter_is_a_clear_error(start_process):
    process = start_process(installed_executable(NODE))
    assert process.wait() == 1
    assert "parameter 'transform_file': must not be empty" in process.output()[1]
    assert 'Traceback' not in process.output()[1]


def test_a_late_subscriber_gets_the_ground_truth_published_before_it_joined(graph, spin_until):
    """Transient-local history: an evaluator matched late still has its first frames' truth."""
    from geometry_msgs.msg import PoseStamped

    from feature_localizer.nodes.qos import GROUND_TRUTH_QOS

    process, node = graph('-p', f'transform_file:={MOCAP_YAML}')
    publisher, received = connect(node, spin_until, PoseStamped)
    poses = [make_pose(sec, (1.0, 2.0, 3.0), YAW_30) for sec in range(10, 15)]
    publish_until(node, spin_until, publisher, poses,
                  lambda: {m.header.stamp.sec for m in received} >= set(range(10, 15)))
    late = []
    node.create_subscription(PoseStamped, 'mav/pose_ground_truth', late.append,
                             GROUND_TRUTH_QOS)
    assert spin_until([node], lambda: {m.header.stamp.sec for m in late} >= set(range(10, 15)))
    check_expected_camera_pose(late[0])
    process.process.send_signal(signal.SIGINT)
    assert process.wait() == 0
