"""Camera calibration files: Kalibr camchain yaml and ROS camera_info yaml, to `CameraModel`.

Also the mapping between `CameraModel` and the fields of ``sensor_msgs/CameraInfo`` (the node
layer copies them into and out of messages).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from typing import Any

import numpy as np

from feature_localizer.core.camera_model import CameraModel, COEFFICIENT_COUNTS
from feature_localizer.core.rigid_transform import FloatArray, RigidTransform
from feature_localizer.core.yaml_config import load_yaml_mapping, to_matrix
from feature_localizer.errors import ConfigError

Path = str | os.PathLike[str]

#: Kalibr distortion model names -> ours (both radtan and equidistant keep their Kalibr names).
KALIBR_DISTORTION_MODELS = {'radtan': 'radtan', 'equidistant': 'equidistant', 'none': 'none'}
#: ROS CameraInfo distortion model names -> ours.
ROS_DISTORTION_MODELS = {'plumb_bob': 'radtan', 'rational_polynomial': 'radtan',
                         'equidistant': 'equidistant', 'none': 'none'}


@dataclass(frozen=True)
class CamchainCamera:
    """One ``camN`` entry of a Kalibr camchain file."""

    key: str
    model: CameraModel
    rostopic: str | None = None
    T_cam_imu: RigidTransform | None = None
    T_cn_cnm1: RigidTransform | None = None
    timeshift_cam_imu: float = 0.0
    cam_overlaps: tuple[int, ...] = ()


def load_camchain(path: Path) -> dict[str, CamchainCamera]:
    """Read every ``camN`` entry of a Kalibr camchain yaml (pinhole cameras), in order.

    Raises
    ------
    ConfigError
        Naming the file and the key (``cam0.intrinsics``, ...): missing, of the wrong type or
        length, an unsupported camera or distortion model, a non-positive focal length.

    """
    doc = load_yaml_mapping(path)
    keys = sorted((k for k in doc if isinstance(k, str) and k.startswith('cam')
                   and k[3:].isdigit()), key=lambda k: int(k[3:]))
    if not keys:
        raise ConfigError(path, 'cam0', 'missing (a Kalibr camchain has cam0, cam1, ...)')
    return {key: _camchain_camera(doc[key], key, path) for key in keys}


def _camchain_camera(entry: Any, key: str, path: Path) -> CamchainCamera:
    if not isinstance(entry, dict):
        raise ConfigError(path, key, 'expected a mapping')
    nested = _Nested(entry, key, path)
    camera_model = nested.string('camera_model')
    if camera_model != 'pinhole':
        raise ConfigError(path, f'{key}.camera_model',
                          f"'{camera_model}' is not supported (only pinhole)")
    fu, fv, pu, pv = nested.numbers('intrinsics', (4,))
    width, height = nested.integers('resolution', 2)
    distortion = nested.string('distortion_model')
    if distortion not in KALIBR_DISTORTION_MODELS:
        raise ConfigError(path, f'{key}.distortion_model', f"'{distortion}' is not one of "
                          f"{', '.join(KALIBR_DISTORTION_MODELS)}")
    model_name = KALIBR_DISTORTION_MODELS[distortion]
    coeffs = (nested.numbers('distortion_coeffs', None) if 'distortion_coeffs' in entry
              else np.zeros(0))
    if model_name == 'none' and np.all(coeffs == 0):
        coeffs = np.zeros(0)
    model = _make_model(path, key, 'distortion_coeffs', width, height,
                        np.array([[fu, 0, pu], [0, fv, pv], [0, 0, 1]]), model_name, coeffs)
    rostopic = entry.get('rostopic')
    if rostopic is not None and not isinstance(rostopic, str):
        raise ConfigError(path, f'{key}.rostopic', 'expected a topic name')
    timeshift = entry.get('timeshift_cam_imu', 0.0)
    if not isinstance(timeshift, (int, float)) or isinstance(timeshift, bool):
        raise ConfigError(path, f'{key}.timeshift_cam_imu', 'expected a number of seconds')
    overlaps = entry.get('cam_overlaps', [])
    if not (isinstance(overlaps, list) and all(isinstance(i, int) for i in overlaps)):
        raise ConfigError(path, f'{key}.cam_overlaps', 'expected a list of camera indices')
    return CamchainCamera(key, model, rostopic, nested.transform('T_cam_imu'),
                          nested.transform('T_cn_cnm1'), float(timeshift), tuple(overlaps))


def camchain_entry(model: CameraModel, rostopic: str | None = None) -> dict[str, Any]:
    """Return the ``camN`` entry of a Kalibr camchain for ``model`` (`load_camchain` reads it)."""
    K = model.K
    entry: dict[str, Any] = {
        'camera_model': 'pinhole',
        'intrinsics': [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])],
        'distortion_model': model.distortion_model,
        'distortion_coeffs': [float(v) for v in model.distortion_coeffs] or [0.0] * 4,
        'resolution': [model.width, model.height],
    }
    if rostopic is not None:
        entry['rostopic'] = rostopic
    return entry


def load_camera_info_yaml(path: Path) -> CameraModel:
    """Read a ROS camera_info yaml (as camera_calibration_parsers writes it).

    Raises
    ------
    ConfigError
        Naming the file and the key, as `load_camchain`.

    """
    doc = load_yaml_mapping(path)
    nested = _Nested(doc, None, path)
    width = nested.integer('image_width')
    height = nested.integer('image_height')
    name = doc.get('camera_name', '')
    K = nested.ros_matrix('camera_matrix', 3, 3)
    distortion = nested.string('distortion_model')
    if distortion not in ROS_DISTORTION_MODELS:
        raise ConfigError(path, 'distortion_model', f"'{distortion}' is not one of "
                          f"{', '.join(ROS_DISTORTION_MODELS)}")
    coeffs = nested.ros_matrix('distortion_coefficients', 1, None).reshape(-1)
    for key, shape in (('rectification_matrix', (3, 3)), ('projection_matrix', (3, 4))):
        if key in doc:
            nested.ros_matrix(key, *shape)
    return _make_model(path, None, 'distortion_coefficients', width, height, K,
                       ROS_DISTORTION_MODELS[distortion], coeffs, str(name))


def load_camera(path: Path, camera: str = 'cam0') -> CameraModel:
    """Read a camera from a camchain (entry ``camera``) or a camera_info yaml.

    A camera_info yaml is recognised by its ``camera_matrix`` key.
    """
    doc = load_yaml_mapping(path)
    if 'camera_matrix' in doc:
        return load_camera_info_yaml(path)
    cameras = load_camchain(path)
    if camera not in cameras:
        raise ConfigError(path, camera, f"missing; the camchain has {', '.join(cameras)}")
    return cameras[camera].model


def camera_info_fields(model: CameraModel) -> dict[str, Any]:
    """Fields of a ``sensor_msgs/CameraInfo`` for ``model`` (no rectification, P = [K | 0]).

    Returns
    -------
    dict
        ``width``, ``height`` (int), ``distortion_model`` (ROS name), ``d`` (list), ``k`` (9),
        ``r`` (9), ``p`` (12), all floats in row-major order.

    """
    if model.distortion_model == 'equidistant':
        ros_model, d = 'equidistant', list(model.distortion_coeffs)
    elif len(model.distortion_coeffs) == 8:
        ros_model, d = 'rational_polynomial', list(model.distortion_coeffs)
    else:
        ros_model = 'plumb_bob'
        d = list(np.pad(model.distortion_coeffs, (0, 5 - len(model.distortion_coeffs))))
    P = np.hstack([model.K, np.zeros((3, 1))])
    return {'width': model.width, 'height': model.height, 'distortion_model': ros_model,
            'd': [float(v) for v in d], 'k': [float(v) for v in model.K.reshape(-1)],
            'r': [float(v) for v in np.eye(3).reshape(-1)],
            'p': [float(v) for v in P.reshape(-1)]}


def camera_from_info_fields(width: int, height: int, distortion_model: str, d: Any, k: Any,
                            name: str = '') -> CameraModel:
    """`CameraModel` of the fields of a ``sensor_msgs/CameraInfo``.

    Raises
    ------
    ValueError
        If the distortion model is unknown, the coefficient count does not fit it, or K is not a
        camera matrix with positive focal lengths.

    """
    if distortion_model not in ROS_DISTORTION_MODELS and distortion_model != '':
        raise ValueError(f"unknown distortion model '{distortion_model}'; known: "
                         f"{', '.join(ROS_DISTORTION_MODELS)}")
    ours = ROS_DISTORTION_MODELS.get(distortion_model, 'none')
    coeffs = np.asarray(d, dtype=np.float64).reshape(-1)
    if ours == 'none' or not np.any(coeffs):
        ours, coeffs = 'none', np.zeros(0)
    return CameraModel(int(width), int(height), np.asarray(k, dtype=np.float64).reshape(3, 3),
                       ours, coeffs, name)


def _make_model(path: Path, prefix: str | None, coeffs_key: str, width: int, height: int,
                K: FloatArray, distortion: str, coeffs: FloatArray, name: str = '') -> CameraModel:
    def key(leaf: str) -> str:
        return f'{prefix}.{leaf}' if prefix else leaf

    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ConfigError(path, key('intrinsics' if prefix else 'camera_matrix'),
                          f'focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}')
    if width <= 0 or height <= 0:
        raise ConfigError(path, key('resolution' if prefix else 'image_width'),
                          f'image size must be positive, got {width}×{height}')
    counts = COEFFICIENT_COUNTS[distortion]
    if len(coeffs) not in counts:
        raise ConfigError(path, key(coeffs_key),
                          f"'{distortion}' takes {' or '.join(map(str, counts))} coefficients, "
                          f'got {len(coeffs)}')
    return CameraModel(width, height, K, distortion, coeffs, name or (prefix or ''))


class _Nested:
    """Typed access to the keys of one mapping of a file, errors naming ``prefix.key``."""

    def __init__(self, doc: dict[str, Any], prefix: str | None, path: Path) -> None:
        self.doc, self.prefix, self.path = doc, prefix, path

    def _key(self, key: str) -> str:
        return f'{self.prefix}.{key}' if self.prefix else key

    def _value(self, key: str) -> Any:
        if key not in self.doc:
            raise ConfigError(self.path, self._key(key), 'missing')
        return self.doc[key]

    def string(self, key: str) -> str:
        value = self._value(key)
        if not isinstance(value, str):
            raise ConfigError(self.path, self._key(key), 'expected a string')
        return value

    def integer(self, key: str) -> int:
        value = self._value(key)
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(self.path, self._key(key), 'expected an integer')
        return value

    def integers(self, key: str, count: int) -> list[int]:
        value = self._value(key)
        if not (isinstance(value, list) and len(value) == count
                and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
            raise ConfigError(self.path, self._key(key), f'expected {count} integers')
        return value

    def numbers(self, key: str, shape: tuple[int, ...] | None) -> FloatArray:
        value = self._value(key)
        if shape is None:
            if not isinstance(value, list):
                raise ConfigError(self.path, self._key(key), 'expected a list of numbers')
            shape = (len(value),)
        return to_matrix(value, self._key(key), shape, self.path)

    def transform(self, key: str) -> RigidTransform | None:
        if key not in self.doc:
            return None
        matrix = self.numbers(key, (4, 4))
        try:
            return RigidTransform.from_matrix(matrix)
        except ValueError as err:
            raise ConfigError(self.path, self._key(key), str(err)) from err

    def ros_matrix(self, key: str, rows: int, cols: int | None) -> FloatArray:
        value = self._value(key)
        if not isinstance(value, dict):
            raise ConfigError(self.path, self._key(key), 'expected {rows, cols, data}')
        for part in ('rows', 'cols', 'data'):
            if part not in value:
                raise ConfigError(self.path, f'{self._key(key)}.{part}', 'missing')
        r, c = value['rows'], value['cols']
        if r != rows or (cols is not None and c != cols) or not isinstance(c, int):
            raise ConfigError(self.path, self._key(key),
                              f"expected {rows}×{cols or 'n'}, got {r}×{c}")
        data = to_matrix(value['data'], f'{self._key(key)}.data', (r * c,), self.path)
        return data.reshape(r, c)
