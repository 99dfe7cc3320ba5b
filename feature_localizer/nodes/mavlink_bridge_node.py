"""Sends the MAV body's pose with its covariance to a flight controller over MAVLink.

Subscribes ``body_pose_with_covariance`` (``geometry_msgs/PoseWithCovarianceStamped``: the
evaluator's ``~/body_pose_with_covariance``, FLU body in the z-up world frame) and sends each
pose to ``endpoint`` (a pymavlink connection string, e.g. ``udpout:127.0.0.1:14540``) as
``ODOMETRY`` or ``VISION_POSITION_ESTIMATE`` (``message``), as ArduPilot and PX4 take external
vision for flight without GPS:

- the body pose in ``MAV_FRAME_LOCAL_FRD`` (``frame:=local_frd``: z down, x along the world
  frame's x axis, which is not north here) or ``MAV_FRAME_LOCAL_NED`` (``frame:=local_ned``, for
  a world frame that is east-north-up), the body FRD; the conversions and the covariance's
  roll/pitch/yaw form are `core.frame_conventions`'s;
- ``time_usec`` the frame's capture time: its header stamp less ``latency_s``;
- the quaternion w first, velocities unknown (NaN, and NaN as the first velocity covariance
  entry), ``reset_counter`` stepped whenever a pose follows a gap of more than ``reset_gap_s``
  (a relocalization: the estimator must not chain the two);
- the 21-entry pose covariance (upper right triangle of x, y, z, roll, pitch, yaw).

Nothing is sent before an autopilot's HEARTBEAT has been heard, nor after ``heartbeat_timeout_s``
without one; the node sends its own HEARTBEAT once a second (an onboard controller). A pose
with a covariance that is not finite and positive definite is never sent. Each refusal is
counted by kind on ``/diagnostics``, with the link status.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import os
import socket
import time
from typing import Any

from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
from rclpy.node import Node

from feature_localizer.core.frame_conventions import (
    covariance_to_mavlink,
    euler_covariance,
    euler_zyx,
    MAVLINK_WORLDS,
    pose_to_mavlink,
    upper_triangle,
)
from feature_localizer.core.pose_refinement import is_usable_covariance
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.nodes.health import NodeHealth
from feature_localizer.nodes.node_runner import run_node
from feature_localizer.nodes.parameters import (
    NodeParameters,
    one_of,
    ParameterError,
    ParameterSpec,
)

NODE_NAME = 'mavlink_bridge_node'
MESSAGES = ('ODOMETRY', 'VISION_POSITION_ESTIMATE')
NO_HEARTBEAT = 'no autopilot heartbeat'
BAD_COVARIANCE = 'covariance not positive definite'

#: pymavlink connection kinds that take HOST:PORT.
NETWORK_ENDPOINTS = ('udpout', 'udpin', 'udp', 'udpbcast', 'tcp', 'tcpin')


def network_endpoint(value: Any) -> str | None:
    """Refuse a network endpoint whose port is not a port or whose host does not resolve."""
    if not isinstance(value, str) or not value:
        return 'must not be empty'
    kind, _, address = value.partition(':')
    if kind not in NETWORK_ENDPOINTS:
        return None  # a serial device or a file: opening it tells
    host, _, port = address.rpartition(':')
    if not port.isdigit() or not 0 < int(port) < 65536:
        return f"'{value}': expected {kind}:HOST:PORT with a port in 1..65535"
    try:
        socket.getaddrinfo(host or '0.0.0.0', int(port))
    except OSError as err:
        return f"'{value}': host '{host}' does not resolve ({err.strerror or err})"
    return None


PARAMETERS = (
    ParameterSpec('endpoint', 'udpout:127.0.0.1:14540', 'pymavlink connection string of the '
                  'autopilot link (udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT, a serial '
                  'device)', read_only=True, check=network_endpoint),
    ParameterSpec('message', 'ODOMETRY', f"MAVLink message to send: {' or '.join(MESSAGES)}",
                  check=one_of(MESSAGES)),
    ParameterSpec('frame', 'local_frd', 'MAVLink local frame: local_frd (the world frame, z '
                  'down) or local_ned (for an east-north-up world frame)',
                  check=one_of(tuple(MAVLINK_WORLDS))),
    ParameterSpec('latency_s', 0.0, 'seconds from capture to the header stamp, subtracted',
                  low=0.0, high=10.0),
    ParameterSpec('reset_gap_s', 1.0, 'a pose after this many seconds without one steps '
                  'reset_counter', low=0.0, high=3600.0),
    ParameterSpec('heartbeat_timeout_s', 3.0, 'seconds after the last autopilot heartbeat '
                  'that poses are still sent', low=0.1, high=60.0),
    ParameterSpec('system_id', 1, "our MAVLink system id (the vehicle's)", read_only=True,
                  low=1, high=255),
    ParameterSpec('component_id', 197, 'our MAVLink component id (197: visual-inertial '
                  'odometry)', read_only=True, low=1, high=255),
)


class MavlinkBridgeNode(Node):
    """Forwards poses with covariance to the autopilot while its heartbeat is heard."""

    def __init__(self, **options: Any) -> None:
        """Build the node; ``options`` go to rclpy's ``Node`` (`node_container`: cli_args)."""
        super().__init__(NODE_NAME, **options)
        self.parameters = NodeParameters(self, PARAMETERS)
        os.environ['MAVLINK20'] = '1'  # ODOMETRY is a MAVLink 2 message
        from pymavlink import mavutil

        self._mavlink = mavutil.mavlink
        p = self.parameters
        try:
            self._link: Any = mavutil.mavlink_connection(
                p['endpoint'], source_system=p['system_id'], source_component=p['component_id'],
                dialect='common', autoreconnect=True)
        except (OSError, ValueError) as err:
            raise ParameterError('endpoint', f"cannot open {p['endpoint']}: {err}") from err
        self.health = NodeHealth(self)
        self._last_heartbeat: float | None = None
        self._last_pose_stamp: float | None = None
        self._reset_counter = 0
        self.create_subscription(PoseWithCovarianceStamped, 'body_pose_with_covariance',
                                 self._on_pose, 10)
        self.create_timer(1.0, self._send_heartbeat)
        self.create_timer(0.05, self._receive)
        self._send_heartbeat()
        self.get_logger().info(f"sending {p['message']} in {p['frame']} to {p['endpoint']}")

    def _send_heartbeat(self) -> None:
        mav = self._mavlink
        self._send(lambda link: link.mav.heartbeat_send(
            mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
            mav.MAV_STATE_ACTIVE))

    def _receive(self) -> None:
        while True:
            try:
                msg = self._link.recv_match(type='HEARTBEAT', blocking=False)
            except (OSError, ValueError) as err:
                self.health.skip('link error', str(err))
                return
            if msg is None:
                break
            if msg.autopilot != self._mavlink.MAV_AUTOPILOT_INVALID:
                if self._last_heartbeat is None:
                    self.get_logger().info(f'autopilot heartbeat from system '
                                           f'{msg.get_srcSystem()}')
                self._last_heartbeat = time.monotonic()
                self.health.count('autopilot heartbeats')
        alive = self._autopilot_alive()
        self.health.show('link', 'autopilot heard' if alive else NO_HEARTBEAT)

    def _autopilot_alive(self) -> bool:
        return (self._last_heartbeat is not None and time.monotonic() - self._last_heartbeat
                <= self.parameters['heartbeat_timeout_s'])

    def _on_pose(self, msg: PoseWithCovarianceStamped) -> None:
        self.health.count('poses in')
        if not self._autopilot_alive():
            self.health.skip(NO_HEARTBEAT, 'pose not sent')
            return
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        try:
            T_world_body = RigidTransform.from_measured_pose([p.x, p.y, p.z],
                                                             [q.x, q.y, q.z, q.w])
        except ValueError as err:
            self.health.skip('broken pose', str(err))
            return
        pose_covariance = np.asarray(msg.pose.covariance, np.float64).reshape(6, 6)
        if not is_usable_covariance(pose_covariance):
            self.health.skip(BAD_COVARIANCE, 'pose not sent without a usable uncertainty')
            return
        frame = self.parameters['frame']
        T = pose_to_mavlink(T_world_body, frame)
        try:
            covariance = euler_covariance(T.R, covariance_to_mavlink(pose_covariance, frame))
        except ValueError as err:
            self.health.skip('attitude', str(err))
            return
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if (self._last_pose_stamp is not None
                and abs(stamp - self._last_pose_stamp) > self.parameters['reset_gap_s']):
            self._reset_counter = (self._reset_counter + 1) % 256
        self._last_pose_stamp = stamp
        time_usec = max(0, round((stamp - self.parameters['latency_s']) * 1e6))
        self._send(lambda link: self._send_pose(link, time_usec, T, covariance))

    def _send_pose(self, link: Any, time_usec: int, T: RigidTransform,
                   covariance: Any) -> None:
        mav, x, y, z = self._mavlink, *(float(v) for v in T.t)
        triangle = upper_triangle(covariance)
        frame_id = (mav.MAV_FRAME_LOCAL_FRD if self.parameters['frame'] == 'local_frd'
                    else mav.MAV_FRAME_LOCAL_NED)
        if self.parameters['message'] == 'ODOMETRY':
            qx, qy, qz, qw = (float(v) for v in T.quat_xyzw)
            nan = math.nan
            link.mav.odometry_send(
                time_usec, frame_id, mav.MAV_FRAME_BODY_FRD, x, y, z, [qw, qx, qy, qz],
                nan, nan, nan, nan, nan, nan, triangle, [nan] + [0.0] * 20,
                self._reset_counter, mav.MAV_ESTIMATOR_TYPE_VISION, 0)
        else:
            roll, pitch, yaw = euler_zyx(T.R)
            link.mav.vision_position_estimate_send(time_usec, x, y, z, roll, pitch, yaw,
                                                   triangle, self._reset_counter)
        self.health.count('poses sent')

    def _send(self, send: Any) -> None:
        try:
            send(self._link)
        except OSError as err:  # the link is down (no route, refused): counted, retried
            self.health.skip('link error', str(err))

    def destroy_node(self) -> None:
        """Close the link, then destroy the node."""
        link = getattr(self, '_link', None)
        if link is not None:
            link.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C; exit status 1 on a bad parameter or endpoint."""
    return run_node(MavlinkBridgeNode, NODE_NAME, args)
