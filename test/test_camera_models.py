"""Camera models and calibration files: distortion round trips, undistortion, bad files named."""

from pathlib import Path

import numpy as np
import pytest

from feature_localizer.core.calibration_files import (
    camera_from_info_fields,
    camera_info_fields,
    load_camchain,
    load_camera,
    load_camera_info_yaml,
)
from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.undistortion import Undistorter
from feature_localizer.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
RADTAN = CameraModel.pinhole(752, 480, 458.654, 457.296, 367.215, 248.375, 'radtan',
                             [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05])
EQUIDISTANT = CameraModel.pinhole(640, 480, 280.0, 281.0, 321.0, 239.0, 'equidistant',
                                  [0.01, -0.005, 0.002, -0.0004])

CAMERA_INFO = '''image_width: 752
image_height: 480
camera_name: mav_cam
camera_matrix:
  rows: 3
  cols: 3
  data: [458.654, 0, 367.215, 0, 457.296, 248.375, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [458.654, 0, 367.215, 0, 0, 457.296, 248.375, 0, 0, 0, 1, 0]
'''


def grid(camera: CameraModel, margin: int = 40) -> np.ndarray:
    xs, ys = np.meshgrid(np.linspace(margin, camera.width - margin, 15),
                         np.linspace(margin, camera.height - margin, 11))
    return np.stack([xs.ravel(), ys.ravel()], axis=1)


@pytest.mark.parametrize('camera', [RADTAN, EQUIDISTANT], ids=['radtan', 'equidistant'])
def test_undistorting_projected_points_recovers_the_rays(camera):
    rng = np.random.default_rng(1)
    xy = rng.uniform([-0.6, -0.4], [0.6, 0.4], size=(200, 2))
    pixels = camera.project(np.column_stack([xy * 2.5, np.full(200, 2.5)]))
    np.testing.assert_allclose(camera.undistort_to_normalized(pixels), xy, atol=1e-7)


def test_radtan_projection_matches_opencv_projectpoints():
    import cv2

    rng = np.random.default_rng(2)
    points = np.column_stack([rng.uniform(-1, 1, (50, 2)), rng.uniform(1.5, 3, 50)])
    expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), RADTAN.K,
                                    RADTAN.distortion_coeffs)
    np.testing.assert_allclose(RADTAN.project(points), expected.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize('policy', ['keep', 'optimal'])
@pytest.mark.parametrize('camera', [RADTAN, EQUIDISTANT], ids=['radtan', 'equidistant'])
def test_undistorted_image_puts_each_point_where_the_pinhole_output_camera_sees_it(camera, policy):
    """A dot drawn at a distorted pixel lands at `undistort_points` of it in the output image."""
    undistorter = Undistorter(camera, policy, alpha=0.0)
    assert not undistorter.output.is_distorted
    for pixel in grid(camera, margin=120)[::17]:
        image = np.zeros((camera.height, camera.width), np.float32)
        x, y = np.round(pixel).astype(int)
        image[y - 1:y + 2, x - 1:x + 2] = 1.0
        out = undistorter.undistort_image(image)
        rows, cols = np.nonzero(out > 0.05)
        weights = out[rows, cols]
        centroid = [np.average(cols, weights=weights), np.average(rows, weights=weights)]
        expected = undistorter.undistort_points([[x, y]])[0]
        np.testing.assert_allclose(centroid, expected, atol=0.35)


def test_remap_tables_are_built_once_and_image_size_is_checked():
    undistorter = Undistorter(RADTAN)
    image = np.zeros((480, 752), np.uint8)
    undistorter.undistort_image(image)
    tables = undistorter._maps
    undistorter.undistort_image(image)
    assert undistorter._maps is tables
    with pytest.raises(ValueError, match='image is 640×480.*752×480'):
        undistorter.undistort_image(np.zeros((480, 640), np.uint8))


def test_optimal_alpha_zero_keeps_only_valid_pixels_and_alpha_one_keeps_all():
    white = np.full((480, 752), 200, np.uint8)
    valid_only = Undistorter(RADTAN, 'optimal', alpha=0.0)
    assert (valid_only.undistort_image(white)[2:-2, 2:-2] > 0).all()
    everything = Undistorter(RADTAN, 'optimal', alpha=1.0)
    # barrel distortion: showing every input pixel leaves black corners and needs a shorter focal
    assert (everything.undistort_image(white) == 0).any()
    assert everything.output.K[0, 0] < valid_only.output.K[0, 0]


def test_shipped_camchain_reads_both_cameras_with_kalibr_fields():
    cameras = load_camchain(REPO / 'config' / 'camchain.yaml')
    assert list(cameras) == ['cam0', 'cam1']
    cam0, cam1 = cameras['cam0'], cameras['cam1']
    assert cam0.rostopic == '/cam0/image_raw' and cam0.model.size == (752, 480)
    np.testing.assert_allclose(cam0.model.K, RADTAN.K)
    np.testing.assert_allclose(cam0.model.distortion_coeffs, RADTAN.distortion_coeffs)
    assert cam1.model.distortion_model == 'none' and not cam1.model.is_distorted


def test_camera_info_yaml_and_camchain_give_the_same_model(tmp_path):
    path = tmp_path / 'camera_info.yaml'
    path.write_text(CAMERA_INFO)
    model = load_camera_info_yaml(path)
    assert model.name == 'mav_cam' and model.distortion_model == 'radtan'
    np.testing.assert_allclose(model.K, RADTAN.K)
    np.testing.assert_allclose(model.distortion_coeffs[:4], RADTAN.distortion_coeffs)
    assert load_camera(path).size == load_camera(REPO / 'config' / 'camchain.yaml').size


@pytest.mark.parametrize('camera', [RADTAN, EQUIDISTANT], ids=['radtan', 'equidistant'])
def test_camera_info_fields_round_trip(camera):
    fields = camera_info_fields(camera)
    assert len(fields['k']) == 9 and len(fields['p']) == 12 and len(fields['r']) == 9
    back = camera_from_info_fields(fields['width'], fields['height'], fields['distortion_model'],
                                   fields['d'], fields['k'])
    point = [[0.3, -0.2, 1.0]]
    np.testing.assert_allclose(back.project(point), camera.project(point), atol=1e-12)
    assert back.distortion_model == camera.distortion_model


CAMCHAIN = {
    'camera_model': 'pinhole', 'intrinsics': [458.0, 457.0, 367.0, 248.0],
    'distortion_model': 'radtan', 'distortion_coeffs': [-0.28, 0.07, 0.0002, 0.00002],
    'resolution': [752, 480], 'rostopic': '/cam0/image_raw',
}


@pytest.mark.parametrize(('change', 'key', 'reason'), [
    ({'intrinsics': None}, 'cam0.intrinsics', 'missing'),
    ({'intrinsics': [458.0, 457.0, 367.0]}, 'cam0.intrinsics', 'expected shape 4'),
    ({'intrinsics': [-458.0, 457.0, 367.0, 248.0]}, 'cam0.intrinsics', 'must be positive'),
    ({'intrinsics': 'fast'}, 'cam0.intrinsics', 'expected numbers'),
    ({'distortion_coeffs': [0.1, 0.2, 0.3]}, 'cam0.distortion_coeffs', 'takes 4 or 5 or 8'),
    ({'distortion_model': 'equidistant', 'distortion_coeffs': [0.1, 0.2]},
     'cam0.distortion_coeffs', 'takes 4 coefficients'),
    ({'distortion_model': 'fov'}, 'cam0.distortion_model', "'fov' is not one of"),
    ({'camera_model': 'omni'}, 'cam0.camera_model', 'only pinhole'),
    ({'resolution': [752.5, 480]}, 'cam0.resolution', 'expected 2 integers'),
    ({'resolution': None}, 'cam0.resolution', 'missing'),
    ({'rostopic': 3}, 'cam0.rostopic', 'topic name'),
    ({'T_cam_imu': [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, 'cam0.T_cam_imu', 'shape 4×4'),
])
def test_malformed_camchain_names_file_and_key(tmp_path, change, key, reason):
    import yaml

    entry = {k: v for k, v in {**CAMCHAIN, **change}.items() if v is not None}
    path = tmp_path / 'camchain.yaml'
    path.write_text(yaml.safe_dump({'cam0': entry}))
    with pytest.raises(ConfigError) as caught:
        load_camchain(path)
    assert caught.value.key == key and str(path) in str(caught.value)
    assert reason in caught.value.reason


@pytest.mark.parametrize(('old', 'new', 'key', 'reason'), [
    ('image_width: 752\n', '', 'image_width', 'missing'),
    ('image_width: 752\n', 'image_width: wide\n', 'image_width', 'expected an integer'),
    ('  data: [458.654, 0, 367.215, 0, 457.296, 248.375, 0, 0, 1]',
     '  data: [458.654, 0, 367.215, 0, 457.296, 248.375, 0, 0]', 'camera_matrix.data',
     'expected shape 9'),
    ('  data: [458.654, 0, 367.215, 0, 457.296, 248.375, 0, 0, 1]',
     '  data: [0, 0, 367.215, 0, 457.296, 248.375, 0, 0, 1]', 'camera_matrix', 'positive'),
    ('distortion_model: plumb_bob', 'distortion_model: ocam', 'distortion_model', 'not one of'),
    ('  cols: 5\n  data: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0]',
     '  cols: 3\n  data: [-0.28340811, 0.07395907, 0.00019359]', 'distortion_coefficients',
     'takes 4 or 5 or 8'),
    ('  rows: 3\n  cols: 4\n', '  rows: 3\n  cols: 3\n', 'projection_matrix', 'expected 3×4'),
])
def test_malformed_camera_info_names_file_and_key(tmp_path, old, new, key, reason):
    assert old in CAMERA_INFO
    path = tmp_path / 'camera_info.yaml'
    path.write_text(CAMERA_INFO.replace(old, new))
    with pytest.raises(ConfigError) as caught:
        load_camera_info_yaml(path)
    assert caught.value.key == key and str(path) in str(caught.value)
    assert reason in caught.value.reason


def test_camchain_without_cameras_and_unknown_camera_are_named(tmp_path):
    path = tmp_path / 'empty.yaml'
    path.write_text('imu0: {}\n')
    with pytest.raises(ConfigError, match=r"key 'cam0': missing"):
        load_camchain(path)
    with pytest.raises(ConfigError, match=r"key 'cam5': missing; the camchain has cam0, cam1"):
        load_camera(REPO / 'config' / 'camchain.yaml', 'cam5')


def test_same_as_compares_size_intrinsics_and_distortion_but_not_the_name():
    from feature_localizer.core.camera_model import CameraModel

    a = CameraModel.pinhole(752, 480, 458.6, 457.3, 367.2, 248.4, 'radtan',
                            [-0.28, 0.07, 0.0002, 1.8e-5], 'cam0')
    assert a.same_as(CameraModel.pinhole(752, 480, 458.6, 457.3, 367.2, 248.4, 'radtan',
                                         [-0.28, 0.07, 0.0002, 1.8e-5], 'other'))
    assert not a.same_as(a.with_intrinsics(a.K))                   # distortion differs
    assert not a.same_as(CameraModel.pinhole(640, 480, 458.6, 457.3, 367.2, 248.4, 'radtan',
                                             [-0.28, 0.07, 0.0002, 1.8e-5]))
    assert not a.same_as(CameraModel.pinhole(752, 480, 458.0, 457.3, 367.2, 248.4, 'radtan',
                                             [-0.28, 0.07, 0.0002, 1.8e-5]))
