"""Mocap messages (``geometry_msgs/PoseStamped`` or ``TransformStamped``) to stamped transforms."""

from __future__ import annotations

from typing import Any

from feature_localizer.core.rigid_transform import RigidTransform


def stamp_seconds(header: Any) -> float:
    """Return a header's stamp in seconds (``builtin_interfaces/Time``: ``sec``, ``nanosec``)."""
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


def pose_of_message(msg: Any) -> tuple[float, RigidTransform]:
    """Return ``(stamp in seconds, transform)`` of a PoseStamped or TransformStamped.

    Raises
    ------
    ValueError
        If the message is neither, or its pose is broken (NaN, infinities, a quaternion that
        is not of unit length: `RigidTransform.from_measured_pose`).

    """
    if hasattr(msg, 'pose'):
        p, q = msg.pose.position, msg.pose.orientation
    elif hasattr(msg, 'transform'):
        p, q = msg.transform.translation, msg.transform.rotation
    else:
        raise ValueError(f'{type(msg).__name__} is neither a PoseStamped nor a TransformStamped')
    return stamp_seconds(msg.header), RigidTransform.from_measured_pose(
        [p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
