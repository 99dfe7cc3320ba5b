"""The MAVLink bridge as a real process, against a pymavlink autopilot on the loopback.

The test is the autopilot: it listens where the bridge sends, sends its HEARTBEAT, and decodes
what arrives. Poses go in over DDS as ``PoseWithCovarianceStamped``; what comes out must be the
same pose and covariance in MAVLink's frames (within float32), and nothing may come out before
the autopilot is heard or for a covariance that is not positive definite.
"""

from __future__ import annotations

import math
import os
import socket

from conftest import installed_executable, parameter_client
import numpy as np
import pytest

from feature_localizer.core.frame_conventions import (
    covariance_to_mavlink,
    euler_covariance,
    euler_zyx,
    pose_to_mavlink,
    upper_triangle,
)
from feature_localizer.core.rigid_transform import RigidTransform

pytestmark = pytest.mark.ros  # needs ROS 2 and the colcon build
os.environ['MAVLINK20'] = '1'  # before pymavlink is imported: the autopilot speaks MAVLink 2

NODE = 'mavlink_bridge_node'


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


def pose_message(stamp_s: float, T: RigidTransform, covariance):
    from geometry_msgs.msg import PoseWithCovarianceStamped

    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = 'world'
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp_s), round(stamp_s % 1 * 1e9)
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z = (float(v) for v in T.t)
    q.x, q.y, q.z, q.w = (float(v) for v in T.quat_xyzw)
    msg.pose.covariance = [float(v) for v in np.asarray(covariance).reshape(36)]
    return msg


@pytest.fixture
def bridge(ros_context, spin_until, start_process):
    """(test node, pose publisher, autopilot connection, received messages, bridge process)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from pymavlink import mavutil
    import rclpy

    port = free_udp_port()
    autopilot = mavutil.mavlink_connection(f'udpin:127.0.0.1:{port}', source_system=1,
                                           source_component=1, dialect='common')
    process = start_process(installed_executable(NODE), '--ros-args', '-p',
                            f'endpoint:=udpout:127.0.0.1:{port}', '-p', 'latency_s:=0.02')
    node = rclpy.create_node('mavlink_bridge_test', context=ros_context)
    diagnostics = []
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 50)
    publisher = node.create_publisher(PoseWithCovarianceStamped, 'body_pose_with_covariance', 10)
    received: list = []

    def take() -> None:
        while (msg := autopilot.recv_match(blocking=False)) is not None:
            received.append(msg)

    yield node, publisher, autopilot, received, take, diagnostics, process
    autopilot.close()
    assert process.interrupt() == 0


def skipped(diagnostics, kind: str) -> int:
    return max((int(kv.value) for array in diagnostics for status in array.status
                if status.hardware_id == NODE for kv in status.values
                if kv.key == f'skipped ({kind})'), default=0)


def test_poses_go_out_as_odometry_in_local_frd_once_the_autopilot_is_heard(bridge, spin_until):
    from pymavlink import mavutil

    node, publisher, autopilot, received, take, diagnostics, process = bridge
    mav = mavutil.mavlink
    T = RigidTransform(np.array([[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0]]),
                       np.array([1.25, -0.5, 1.8]))
    rng = np.random.default_rng(9)
    A = rng.normal(size=(6, 6))
    covariance = (A @ A.T + np.eye(6)) * 1e-5

    # the bridge's own heartbeat arrives; without the autopilot's, poses are held back
    assert spin_until([node], lambda: take() or any(
        m.get_type() == 'HEARTBEAT' and m.type == mav.MAV_TYPE_ONBOARD_CONTROLLER
        for m in received), 30), process.log()
    assert spin_until([node], lambda: publisher.publish(pose_message(10.0, T, covariance))
                      or skipped(diagnostics, 'no autopilot heartbeat') > 0, 30)
    take()
    assert not any(m.get_type() == 'ODOMETRY' for m in received)

    def heartbeat_and_pose(stamp: float, cov) -> None:
        autopilot.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0,
                                     mav.MAV_STATE_ACTIVE)
        publisher.publish(pose_message(stamp, T, cov))
        take()

    def odometry(stamp_us: int) -> list:
        return [m for m in received if m.get_type() == 'ODOMETRY' and m.time_usec == stamp_us]

    assert spin_until([node], lambda: heartbeat_and_pose(20.5, covariance)
                      or odometry(20_480_000), 30), process.log()
    sent = odometry(20_480_000)[0]  # time_usec: the stamp less latency_s
    expected = pose_to_mavlink(T, 'local_frd')
    assert (sent.frame_id, sent.child_frame_id) == (mav.MAV_FRAME_LOCAL_FRD,
                                                    mav.MAV_FRAME_BODY_FRD)
    np.testing.assert_allclose([sent.x, sent.y, sent.z], expected.t, rtol=1e-6, atol=1e-6)
    qx, qy, qz, qw = expected.quat_xyzw
    np.testing.assert_allclose(np.array(sent.q) * np.sign(sent.q[0] * qw), [qw, qx, qy, qz],
                               atol=1e-6)
    assert all(math.isnan(v) for v in (sent.vx, sent.vy, sent.vz, sent.rollspeed))
    assert math.isnan(sent.velocity_covariance[0])
    triangle = upper_triangle(euler_covariance(expected.R,
                                               covariance_to_mavlink(covariance, 'local_frd')))
    np.testing.assert_allclose(sent.pose_covariance, triangle, rtol=1e-6, atol=1e-12)
    first_reset = sent.reset_counter

    # a covariance that is not positive definite is never sent; the next good pose is
    indefinite = covariance.copy()
    indefinite[5, 5] = -1e-6
    assert spin_until([node], lambda: heartbeat_and_pose(20.6, indefinite)
                      or skipped(diagnostics, 'covariance not positive definite') > 0, 30)
    assert spin_until([node], lambda: heartbeat_and_pose(20.7, covariance)
                      or odometry(20_680_000), 30)
    assert odometry(20_580_000) == []
    # a pose after a gap (a relocalization) steps reset_counter
    assert spin_until([node], lambda: heartbeat_and_pose(30.0, covariance)
                      or odometry(29_980_000), 30)
    assert odometry(29_980_000)[0].reset_counter == first_reset + 1
    node.destroy_node()


def test_vision_position_estimate_when_asked_live(bridge, spin_until):
    from pymavlink import mavutil

    node, publisher, autopilot, received, take, diagnostics, process = bridge
    mav = mavutil.mavlink
    client = parameter_client(node, NODE, spin_until)
    from rclpy.parameter import Parameter

    future = client.set_parameters([Parameter('message', value='VISION_POSITION_ESTIMATE')])
    assert spin_until([node], future.done, 30) and future.result().results[0].successful
    refused = client.set_parameters([Parameter('frame', value='local_enu')])
    assert spin_until([node], refused.done, 30)
    assert not refused.result().results[0].successful
    T = RigidTransform(np.eye(3), np.array([0.3, 0.4, 2.0]))
    covariance = np.diag([1e-4, 2e-4, 3e-4, 1e-5, 2e-5, 3e-5])

    def heartbeat_and_pose() -> None:
        autopilot.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                     0, 0, mav.MAV_STATE_ACTIVE)
        publisher.publish(pose_message(5.0, T, covariance))
        take()

    def estimates() -> list:
        return [m for m in received if m.get_type() == 'VISION_POSITION_ESTIMATE']

    assert spin_until([node], lambda: heartbeat_and_pose() or estimates(), 30), process.log()
    sent = estimates()[0]
    expected = pose_to_mavlink(T, 'local_frd')
    np.testing.assert_allclose([sent.x, sent.y, sent.z], expected.t, atol=1e-6)
    np.testing.assert_allclose([sent.roll, sent.pitch, sent.yaw], euler_zyx(expected.R),
                               atol=1e-6)
    # level flight: roll, pitch, yaw variances are the world-axis ones (z and y flipped)
    np.testing.assert_allclose(sent.covariance[15], 1e-5, rtol=1e-5)  # roll-roll
    np.testing.assert_allclose(sent.covariance[20], 3e-5, rtol=1e-5)  # yaw-yaw
    node.destroy_node()


@pytest.mark.parametrize('endpoint, reason', [
    ('udpout:no-such-host.invalid:14540', "host 'no-such-host.invalid' does not resolve"),
    ('udpout:127.0.0.1:99999', 'with a port in 1..65535'),
    ('udpin:127.0.0.1:port', 'with a port in 1..65535'),
])
def test_a_bad_endpoint_is_refused_at_start_up(start_process, endpoint, reason):
    process = start_process(installed_executable(NODE), '--ros-args', '-p',
                            f'endpoint:={endpoint}')
    assert process.wait(60) == 1
    stderr = process.output()[1]
    assert "parameter 'endpoint':" in stderr and reason in stderr, stderr
    assert 'Traceback' not in stderr
