"""From motion-capture body poses to camera poses in the world frame.

A ground-truth camera pose is ``T_world_cam = T_world_mocap @ T_mocap_body @ T_body_cam``: the
mocap system reports ``T_mocap_body``; the two fixed transforms come from a yaml file in one of
two forms (matrices are row-major nested lists)::

    # the dataset folder's mocap.yaml
    topic: /vicon/mav/pose          # optional: where the bag holds the mocap poses
    T_world_mocap: [[...4...], [...4...], [...4...], [0, 0, 0, 1]]
    T_body_cam: [[...], [...], [...], [0, 0, 0, 1]]   # optional, identity if absent
    time_offset_s: 0.0              # optional: mocap clock minus camera clock, seconds

    # the thesis's position_rotation_transform form: rotate, then translate
    R: [[...3...], [...3...], [...3...]]
    t: [x, y, z]
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import os
from typing import Any

from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.core.yaml_config import load_yaml_mapping, read_matrix
from feature_localizer.errors import ConfigError


@dataclass(frozen=True)
class MocapTransform:
    """The fixed transforms that turn mocap body poses into world camera poses."""

    T_world_mocap: RigidTransform
    T_body_cam: RigidTransform = field(default_factory=RigidTransform.identity)
    topic: str | None = None
    #: Mocap clock minus camera clock: the mocap pose of a frame stamped t is the one at t + this.
    time_offset_s: float = 0.0

    def camera_in_world(self, T_mocap_body: RigidTransform) -> RigidTransform:
        """``T_world_cam`` of a mocap measurement ``T_mocap_body``."""
        return self.T_world_mocap @ T_mocap_body @ self.T_body_cam


def load_mocap_transform(path: str | os.PathLike[str]) -> MocapTransform:
    """Read a `MocapTransform` from a yaml file (either form of the module docstring).

    Raises
    ------
    ConfigError
        Naming the file and the key: missing or both forms given, wrong shape, not a rotation.

    """
    doc = load_yaml_mapping(path)
    has_matrix = 'T_world_mocap' in doc
    has_plain = 'R' in doc or 't' in doc
    if has_matrix and has_plain:
        raise ConfigError(path, 'T_world_mocap', 'give either T_world_mocap or R and t, not both')
    if not has_matrix and not has_plain:
        raise ConfigError(path, 'T_world_mocap', 'missing (or give R and t)')
    if has_matrix:
        T_world_mocap = _transform_from_matrix(doc, 'T_world_mocap', path)
        T_body_cam = (_transform_from_matrix(doc, 'T_body_cam', path)
                      if 'T_body_cam' in doc else RigidTransform.identity())
    else:
        R = read_matrix(doc, 'R', (3, 3), path)
        t = read_matrix(doc, 't', (3,), path)
        T_world_mocap = _checked(
            lambda: RigidTransform.from_rotation_translation(R, t), 'R', path)
        T_body_cam = RigidTransform.identity()
    topic = doc.get('topic')
    if topic is not None and not (isinstance(topic, str) and topic):
        raise ConfigError(path, 'topic', 'expected a topic name')
    offset = doc.get('time_offset_s', 0.0)
    if not isinstance(offset, (int, float)) or isinstance(offset, bool) or offset != offset:
        raise ConfigError(path, 'time_offset_s', 'expected a number of seconds')
    return MocapTransform(T_world_mocap, T_body_cam, topic, float(offset))


def mocap_transform_document(mocap: MocapTransform) -> dict[str, Any]:
    """Return the yaml document of ``mocap`` in the dataset folder's form (the loader reads it)."""
    doc: dict[str, Any] = {}
    if mocap.topic is not None:
        doc['topic'] = mocap.topic
    doc['T_world_mocap'] = mocap.T_world_mocap.as_matrix().tolist()
    doc['T_body_cam'] = mocap.T_body_cam.as_matrix().tolist()
    doc['time_offset_s'] = mocap.time_offset_s
    return doc


def _transform_from_matrix(
    doc: dict[str, Any], key: str, path: str | os.PathLike[str],
) -> RigidTransform:
    matrix = read_matrix(doc, key, (4, 4), path)
    return _checked(lambda: RigidTransform.from_matrix(matrix), key, path)


def _checked(
    make: Callable[[], RigidTransform], key: str, path: str | os.PathLike[str],
) -> RigidTransform:
    try:
        return make()
    except ValueError as err:
        raise ConfigError(path, key, str(err)) from err
