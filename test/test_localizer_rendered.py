"""The Localizer on rendered views of a real orthophoto: known poses must come back.

For an undistorted pinhole camera a view of the ground plane is an exact homography of the
orthophoto, so the rendered frames carry exact ground truth. The map is a nadir view from 60 m;
frames are taken over a grid of yaw (0-300° by 60°), roll/pitch up to 10° and heights 0.7-1.5×
the map's, 3 m / 2 m off the map camera's axis.
"""

import math

import numpy as np
import pytest

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.localizer import Localizer
from feature_localizer.core.map_view import MapView
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.sim.camera_renderer import render_view

pytestmark = pytest.mark.slow

MAP_HEIGHT = 60.0
NADIR = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])  # optical z down, image x east
MAP_CAMERA = CameraModel.pinhole(1280, 960, 600.0, 600.0, 639.5, 479.5)
FRAME_CAMERA = CameraModel.pinhole(752, 480, 458.654, 457.296, 367.215, 248.375)
GRID = [(yaw, roll, pitch, scale) for yaw in range(0, 360, 60)
        for roll, pitch in ((0, 0), (10, 0), (0, -10), (7, 7)) for scale in (0.7, 1.0, 1.5)]
#: Largest position error (fraction of height) and orientation error (degrees) per algorithm.
TOLERANCES = {'SIFT': (0.003, 0.2), 'AKAZE': (0.003, 0.2), 'ORB': (0.01, 0.5),
              'BRISK': (0.01, 0.5)}


def rotation(axis, degrees):
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return {'x': np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            'y': np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            'z': np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def camera_pose(yaw, roll, pitch, height):
    R = rotation('z', yaw) @ rotation('y', pitch) @ rotation('x', roll) @ NADIR
    return RigidTransform(R, np.array([3.0, -2.0, height]))


def rotation_error_deg(A, B):
    return math.degrees(math.acos(np.clip((np.trace(A @ B.T) - 1) / 2, -1, 1)))


@pytest.fixture(scope='module')
def map_view(forest_texture):
    T_world_map = RigidTransform(NADIR, np.array([0.0, 0.0, MAP_HEIGHT]))
    return MapView(render_view(forest_texture, MAP_CAMERA, T_world_map), MAP_CAMERA,
                   T_world_map)


@pytest.mark.parametrize('algorithm', list(TOLERANCES))
def test_pose_is_recovered_over_the_whole_grid(algorithm, map_view, forest_texture):
    localizer = Localizer(map_view, FRAME_CAMERA, algorithm)
    max_position, max_rotation = TOLERANCES[algorithm]
    worst = []
    for yaw, roll, pitch, scale in GRID:
        truth = camera_pose(yaw, roll, pitch, MAP_HEIGHT * scale)
        result = localizer.localize(render_view(forest_texture, FRAME_CAMERA, truth))
        assert result.localized, (yaw, roll, pitch, scale, result.failure)
        position = np.linalg.norm(result.T_world_cam.t - truth.t) / truth.t[2]
        orientation = rotation_error_deg(result.T_world_cam.R, truth.R)
        worst.append((position, orientation, (yaw, roll, pitch, scale)))
    by_position = max(worst, key=lambda w: w[0])
    by_rotation = max(worst, key=lambda w: w[1])
    assert by_position[0] <= max_position, by_position
    assert by_rotation[1] <= max_rotation, by_rotation


def test_result_carries_counts_footprint_timings_and_decomposition(map_view, forest_texture):
    truth = camera_pose(30, 0, 0, MAP_HEIGHT)
    result = Localizer(map_view, FRAME_CAMERA, 'ORB').localize(
        render_view(forest_texture, FRAME_CAMERA, truth))
    assert result.localized and result.failure is None
    assert result.features_map > 500 and result.features_frame > 500
    assert result.features_frame >= result.matches_ratio >= result.inliers >= 12
    assert 0 < result.inlier_ratio <= 1
    assert set(result.timings_ms) == {'detect', 'match', 'homography', 'decompose', 'refine',
                                      'total'}
    assert result.timings_ms['total'] >= max(v for k, v in result.timings_ms.items()
                                             if k != 'total')
    # the ground point that the frame's centre pixel sees, as the map camera sees it
    ray = truth.R @ np.linalg.solve(FRAME_CAMERA.K, [375.5, 239.5, 1.0])
    ground = truth.t - ray * truth.t[2] / ray[2]
    centre_in_map = MAP_CAMERA.project([NADIR.T @ (ground - [0, 0, MAP_HEIGHT])])
    np.testing.assert_allclose(result.footprint_xy[0], centre_in_map[0], atol=1.0)
    assert result.decomposition.rule in ('only_visible', 'normal_prior', 'small_tilt')
    # the decomposition's own normal (before the refinement) is good to about 1° with ORB:
    # 0.6–1.0° over yaws 0–90° (and as much before ORB's keypoints were corrected)
    np.testing.assert_allclose(result.decomposition.motion.normal, [0, 0, 1], atol=0.03)


def test_texture_free_frame_is_a_failed_result_not_an_exception(map_view):
    localizer = Localizer(map_view, FRAME_CAMERA, 'SIFT')
    result = localizer.localize(np.full((480, 752), 128, np.uint8))
    assert not result.localized and 'no features' in result.failure
    assert result.features_frame == 0 and result.features_map == len(localizer.map_features)


def test_switching_the_algorithm_recomputes_map_features_once(map_view, forest_texture):
    localizer = Localizer(map_view, FRAME_CAMERA, 'ORB')
    orb_map = localizer.map_features
    localizer.set_algorithm('AKAZE', threshold=0.002)
    assert localizer.algorithm.name == 'AKAZE' and localizer.map_features is not orb_map
    assert localizer.map_features.descriptors.shape[1] == 61
    with pytest.raises(ValueError, match="unknown feature algorithm 'SURFF'"):
        localizer.set_algorithm('SURFF')
    assert localizer.algorithm.name == 'AKAZE'  # the refused switch changed nothing
    truth = camera_pose(120, 5, 0, MAP_HEIGHT * 0.9)
    assert localizer.localize(render_view(forest_texture, FRAME_CAMERA, truth)).localized


def test_frame_of_the_wrong_size_is_refused(map_view):
    with pytest.raises(ValueError, match='frame is 640×480, the camera model is 752×480'):
        Localizer(map_view, FRAME_CAMERA, 'ORB').localize(np.zeros((480, 640), np.uint8))
