"""Mocap transform files: both yaml forms give the right world camera pose; bad files are named."""

import math
from pathlib import Path

import numpy as np
import pytest

from feature_localizer.core.mocap_transform import load_mocap_transform
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'mocap.yaml'
    path.write_text(text)
    return path


def test_shipped_example_maps_a_level_body_to_a_downward_camera():
    transform = load_mocap_transform(REPO / 'config' / 'mocap.yaml')
    assert transform.topic == '/vicon/mav/pose'
    T_world_cam = transform.camera_in_world(RigidTransform.identity())
    # 90° yaw between mocap and world, camera 5 cm below the body, optical axis down
    np.testing.assert_allclose(T_world_cam.t, [1.5, 0.2, -0.05], atol=1e-12)
    np.testing.assert_allclose(T_world_cam.R[:, 2], [0, 0, -1], atol=1e-12)


def test_plain_rotation_translation_form_rotates_then_translates(tmp_path):
    path = write(tmp_path, 'R: [[0, -1, 0], [1, 0, 0], [0, 0, 1]]\nt: [10, 20, 30]\n')
    transform = load_mocap_transform(path)
    T_mocap_body = RigidTransform.from_pose([1, 2, 3], [0, 0, 0, 1])
    np.testing.assert_allclose(transform.camera_in_world(T_mocap_body).t, [8, 21, 33])
    assert transform.topic is None


def test_body_to_camera_offset_is_applied_in_the_body_frame(tmp_path):
    path = write(tmp_path, (
        'T_world_mocap: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n'
        'T_body_cam: [[1,0,0,0.1],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n'))
    yaw = math.radians(90)
    T_mocap_body = RigidTransform.from_pose(
        [0, 0, 1], [0, 0, math.sin(yaw / 2), math.cos(yaw / 2)])
    # 10 cm along body x, which points along mocap y after the quarter turn
    np.testing.assert_allclose(
        load_mocap_transform(path).camera_in_world(T_mocap_body).t, [0, 0.1, 1], atol=1e-12)


@pytest.mark.parametrize(('text', 'key', 'reason'), [
    ('topic: /vicon/mav/pose\n', 'T_world_mocap', 'missing'),
    ('R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n', 't', 'missing'),
    ('t: [1, 2, 3]\n', 'R', 'missing'),
    ('T_world_mocap: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n', 'T_world_mocap', 'shape 4×4'),
    ('T_world_mocap: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\nR: [[1,0,0],[0,1,0],[0,0,1]]\n',
     'T_world_mocap', 'not both'),
    ('T_world_mocap: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\nT_body_cam: [[2,0,0,0],'
     '[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n', 'T_body_cam', 'not orthonormal'),
    ('R: [[1, 0, 0], [0, 1, 0], [0, 0, -1]]\nt: [0, 0, 0]\n', 'R', 'reflection'),
    ('R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nt: [0, .nan, 0]\n', 't', 'non-finite'),
    ('R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nt: [a, b, c]\n', 't', 'expected numbers'),
    ('T_world_mocap: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\ntopic: 5\n', 'topic',
     'topic name'),
])
def test_malformed_file_error_names_file_and_key(tmp_path, text, key, reason):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as caught:
        load_mocap_transform(path)
    assert caught.value.path == str(path) and caught.value.key == key
    message = str(caught.value)
    assert str(path) in message and f"'{key}'" in message and reason in message


def test_unreadable_or_invalid_yaml_names_the_file_and_the_line(tmp_path):
    missing = tmp_path / 'absent.yaml'
    with pytest.raises(ConfigError, match='absent.yaml: cannot read'):
        load_mocap_transform(missing)
    broken = write(tmp_path, 'R: [[1, 0, 0]\nt: [1, 2, 3]\n')
    with pytest.raises(ConfigError, match=r'mocap.yaml: invalid yaml at line 2'):
        load_mocap_transform(broken)
    listing = write(tmp_path, '- 1\n- 2\n')
    with pytest.raises(ConfigError, match='expected a mapping'):
        load_mocap_transform(listing)
