"""Message <-> core conversions at the node boundary (the only place that knows both)."""

from __future__ import annotations

import math

from geometry_msgs.msg import Pose, Transform

from feature_localizer.core.rigid_transform import RigidTransform


def pose_is_finite(pose: Pose) -> bool:
    """Whether every number of ``pose`` is finite and its quaternion is not zero."""
    p, q = pose.position, pose.orientation
    values = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    return all(math.isfinite(v) for v in values) and any(v != 0.0 for v in values[3:])


def transform_is_finite(transform: Transform) -> bool:
    """Whether every number of ``transform`` is finite and its quaternion is not zero."""
    return pose_is_finite(_transform_as_pose(transform))


def pose_to_rigid(pose: Pose) -> RigidTransform:
    """``T_frame_body`` of a pose given in ``frame``."""
    p, q = pose.position, pose.orientation
    return RigidTransform.from_pose([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])


def transform_to_rigid(transform: Transform) -> RigidTransform:
    """``T_parent_child`` of a ``geometry_msgs/Transform``."""
    return pose_to_rigid(_transform_as_pose(transform))


def rigid_to_pose(T: RigidTransform) -> Pose:
    """Pose message of ``T`` (the pose of its child frame in its parent frame)."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T.t)
    q = T.quat_xyzw
    pose.orientation.x, pose.orientation.y = float(q[0]), float(q[1])
    pose.orientation.z, pose.orientation.w = float(q[2]), float(q[3])
    return pose


def _transform_as_pose(transform: Transform) -> Pose:
    pose = Pose()
    t = transform.translation
    pose.position.x, pose.position.y, pose.position.z = t.x, t.y, t.z
    pose.orientation = transform.rotation
    return pose
