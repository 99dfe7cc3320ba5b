"""Scenario manifests: small yaml files in ``bags/`` that describe one synthetic flight.

::

    name: hover_rotate
    description: ...
    duration_s: 36            # flight length
    camera_rate_hz: 20        # frames per second of cam0
    mocap_rate_hz: 120        # mocap poses per second
    seed: 1                   # sensor noise; the same seed renders the same bag
    texture: {image: yellowstone_forest.png, gsd_m: 0.00175, color: false}
    map: {height_m: 1.0, centre_xy: [0, 0], yaw_deg: 0, intrinsics: [...], resolution: [...]}
    sensor: {noise_sigma: 1.5, gain_amplitude: 0.1, gain_period_s: 12,
             exposure_s: 0.0, blur_samples: 1}
    trajectory: {type: hover_rotate, height: 1.0, turns: 3}
    vibration: {tilt_rms_deg: 1.0, yaw_rms_deg: 0.5, position_rms_m: 0.004,
                min_hz: 0.3, max_hz: 12}     # jitter about the trajectory (default: none)
    time_offset_s: 0.0        # mocap clock minus camera clock
    camchain: config/camchain.yaml   # cam0 = the MAV camera (package file or path)
    mocap: config/mocap.yaml         # T_world_mocap and T_body_cam

Every key but ``name`` and ``trajectory`` has a default; an unknown key is refused (a typo must
not silently fall back to a default).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
import os
from pathlib import Path
from typing import Any

import numpy as np

from feature_localizer.core.calibration_files import load_camchain
from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.mocap_transform import load_mocap_transform, MocapTransform
from feature_localizer.core.yaml_config import load_yaml_mapping
from feature_localizer.errors import ConfigError
from feature_localizer.package_files import package_file, PackageFileNotFoundError
from feature_localizer.sim.trajectories import make_trajectory, Trajectory, vibrating, Vibration


@dataclass(frozen=True)
class TextureSpec:
    """The ground: an image (a sample-data name or a path) and its metres per pixel."""

    image: str = 'yellowstone_forest.png'
    gsd_m: float = 0.00175
    color: bool = False
    #: Beyond the image: ``black``, or ``mirror`` (the world goes on, mirrored at the edges).
    border: str = 'black'


@dataclass(frozen=True)
class MapSpec:
    """The map camera (cam1): nadir over ``centre_xy`` at ``height_m``, image top at ``yaw_deg``.

    ``intrinsics`` (fu, fv, cu, cv) and ``resolution`` default to the camchain's cam1.
    """

    height_m: float = 1.0
    centre_xy: tuple[float, float] = (0.0, 0.0)
    yaw_deg: float = 0.0
    intrinsics: tuple[float, float, float, float] | None = None
    resolution: tuple[int, int] | None = None
    #: Another day's light on the map: ``255 · gain · (I / 255) ** gamma`` times a shading
    #: ramp from ``1 - shading`` (west) to ``1 + shading`` (east).
    gain: float = 1.0
    gamma: float = 1.0
    shading: float = 0.0


@dataclass(frozen=True)
class SensorSpec:
    """Sensor effects: Gaussian noise (grey levels), a slow exposure gain change, motion blur.

    The gain is ``1 + gain_amplitude · sin(2π t / gain_period_s)``; a frame integrates the
    motion over ``exposure_s`` with ``blur_samples`` renders (1: no blur).
    """

    noise_sigma: float = 1.5
    gain_amplitude: float = 0.1
    gain_period_s: float = 12.0
    exposure_s: float = 0.0
    blur_samples: int = 1
    #: ``sensor_msgs/Imu`` on /imu (0: none): the body's attitude with a fixed tilt bias of
    #: ``imu_bias_deg`` and white noise of ``imu_noise_deg`` per axis.
    imu_rate_hz: float = 0.0
    imu_noise_deg: float = 0.3
    imu_bias_deg: float = 1.0
    #: ``sensor_msgs/Range`` on /range (0: none): distance along the body's −z axis to the
    #: ground, noise ``range_noise_m + range_noise_rel · distance``, up to ``range_max_m``.
    range_rate_hz: float = 0.0
    range_noise_m: float = 0.02
    range_noise_rel: float = 0.01
    range_max_m: float = 1000.0


@dataclass(frozen=True)
class Scenario:
    """A loaded manifest; `trajectory`, `camera` and `mocap` are ready to use."""

    name: str
    description: str
    duration_s: float
    camera_rate_hz: float
    mocap_rate_hz: float
    seed: int
    texture: TextureSpec
    map: MapSpec
    sensor: SensorSpec
    trajectory: Trajectory
    camera: CameraModel
    map_camera: CameraModel
    mocap: MocapTransform
    #: cam0's ``rostopic`` in the camchain, if it names one.
    image_topic: str | None = None
    start_time_s: float = 1_700_000_000.0
    document: dict[str, Any] = field(default_factory=dict)


TOP_KEYS = {'name', 'description', 'duration_s', 'camera_rate_hz', 'mocap_rate_hz', 'seed',
            'texture', 'map', 'sensor', 'trajectory', 'vibration', 'time_offset_s', 'camchain',
            'mocap', 'start_time_s'}


def find_scenario(name_or_path: str | os.PathLike[str]) -> Path:
    """Return a manifest path, or the package's ``bags/NAME.yaml`` for a bare scenario name."""
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml') or path.exists():
        return path
    try:
        return package_file(f'bags/{name_or_path}.yaml')
    except PackageFileNotFoundError:
        raise ConfigError(path, None, 'no such scenario manifest; the package has: '
                          f'{", ".join(scenario_names())}') from None


def scenario_names() -> list[str]:
    """Names of the package's scenario manifests."""
    try:
        return sorted(p.stem for p in package_file('bags').glob('*.yaml'))
    except PackageFileNotFoundError:
        return []


def load_scenario(name_or_path: str | os.PathLike[str],
                  duration_s: float | None = None) -> Scenario:
    """Read a manifest (``duration_s`` overrides the manifest's, for short test flights).

    Raises
    ------
    ConfigError
        Naming the manifest and the key: unknown or missing keys, wrong types, an unknown
        trajectory or trajectory parameter.

    """
    path = find_scenario(name_or_path)
    doc = load_yaml_mapping(path)
    unknown = sorted(set(doc) - TOP_KEYS)
    if unknown:
        raise ConfigError(path, unknown[0], f"unknown key; known: {', '.join(sorted(TOP_KEYS))}")
    name = _typed(doc, 'name', str, None, path)
    duration = duration_s if duration_s is not None else _positive(doc, 'duration_s', 30.0, path)
    texture = _section(TextureSpec, doc, 'texture', path)
    map_spec = _section(MapSpec, doc, 'map', path)
    sensor = _section(SensorSpec, doc, 'sensor', path)
    camchain_path = _config_path(doc, 'camchain', 'config/camchain.yaml', path)
    cameras = load_camchain(camchain_path)
    if 'cam0' not in cameras:
        raise ConfigError(camchain_path, 'cam0', 'missing (the MAV camera)')
    mocap = load_mocap_transform(_config_path(doc, 'mocap', 'config/mocap.yaml', path))
    offset = _typed(doc, 'time_offset_s', (int, float), 0.0, path)
    mocap = MocapTransform(mocap.T_world_mocap, mocap.T_body_cam, mocap.topic, float(offset))
    trajectory_doc = _typed(doc, 'trajectory', dict, None, path)
    kind = trajectory_doc.get('type')
    try:
        trajectory = make_trajectory(str(kind), duration,
                                     {k: v for k, v in trajectory_doc.items() if k != 'type'})
    except ValueError as err:
        raise ConfigError(path, 'trajectory', str(err)) from None
    try:
        vibration = _section(Vibration, doc, 'vibration', path)
    except ValueError as err:
        raise ConfigError(path, 'vibration', str(err)) from None
    seed = _typed(doc, 'seed', int, 0, path)
    if vibration.active:
        trajectory = vibrating(trajectory, vibration, seed)
    return Scenario(
        name=name, description=_typed(doc, 'description', str, '', path), duration_s=duration,
        camera_rate_hz=_positive(doc, 'camera_rate_hz', 20.0, path),
        mocap_rate_hz=_positive(doc, 'mocap_rate_hz', 120.0, path),
        seed=seed, texture=texture, map=map_spec, sensor=sensor,
        trajectory=trajectory, camera=cameras['cam0'].model,
        map_camera=_map_camera(map_spec, cameras.get('cam1'), cameras['cam0'].model, path),
        mocap=mocap, image_topic=cameras['cam0'].rostopic,
        start_time_s=float(_typed(doc, 'start_time_s', (int, float), 1_700_000_000.0, path)),
        document=dict(doc, duration_s=duration))


def _map_camera(spec: MapSpec, cam1: Any, cam0: CameraModel, path: Path) -> CameraModel:
    base = cam1.model if cam1 is not None else cam0.with_intrinsics(cam0.K)
    for key, value, count in (('intrinsics', spec.intrinsics, 4),
                              ('resolution', spec.resolution, 2)):
        if value is not None and len(value) != count:
            raise ConfigError(path, f'map.{key}', f'expected {count} numbers, got {len(value)}')
    if spec.intrinsics is None and spec.resolution is None:
        return base.with_intrinsics(base.K)
    fu, fv, cu, cv = spec.intrinsics or (base.K[0, 0], base.K[1, 1], base.K[0, 2], base.K[1, 2])
    width, height = (int(v) for v in spec.resolution) if spec.resolution else base.size
    try:
        return CameraModel.pinhole(width, height, fu, fv, cu, cv, name='cam1')
    except ValueError as err:
        raise ConfigError(path, 'map.intrinsics', str(err)) from None


def _config_path(doc: dict[str, Any], key: str, default: str, manifest: Path) -> Path:
    value = _typed(doc, key, str, default, manifest)
    path = Path(value)
    if path.is_absolute():
        return path
    beside = manifest.parent / path
    if beside.exists():
        return beside
    try:
        return package_file(value)
    except PackageFileNotFoundError:
        raise ConfigError(manifest, key, f'{value}: not found beside the manifest nor in the '
                          'package') from None


def _section(kind: type[Any], doc: dict[str, Any], key: str, path: Path) -> Any:
    section = _typed(doc, key, dict, {}, path)
    known = {f.name: f for f in fields(kind)}
    values: dict[str, Any] = {}
    for name, value in section.items():
        spec = known.get(name)
        if spec is None:
            raise ConfigError(path, f'{key}.{name}', f"unknown key; known: {', '.join(known)}")
        default = getattr(kind(), name)
        values[name] = _coerce(value, default, f'{key}.{name}', path)
    return kind(**values)


def _coerce(value: Any, default: Any, key: str, path: Path) -> Any:
    """``value`` converted to the type of ``default`` (tuples keep their length)."""
    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError('expected true or false')
            return value
        if isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError('expected an integer')
            return value
        if isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError('expected a number')
            return float(value)
        if isinstance(default, str):
            if not isinstance(value, str):
                raise TypeError('expected a string')
            return value
        if isinstance(default, tuple) or default is None:
            numbers = np.asarray(value, dtype=np.float64).reshape(-1)
            if isinstance(default, tuple) and len(numbers) != len(default):
                raise TypeError(f'expected {len(default)} numbers')
            return tuple(float(v) for v in numbers)
    except (TypeError, ValueError) as err:
        raise ConfigError(path, key, str(err)) from None
    raise ConfigError(path, key, 'unsupported value')


def _typed(doc: dict[str, Any], key: str, kind: Any, default: Any, path: Path) -> Any:
    if key not in doc:
        if default is None:
            raise ConfigError(path, key, 'missing')
        return default
    value = doc[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise ConfigError(path, key, f'expected {getattr(kind, "__name__", "a number")}, got '
                          f'{type(value).__name__}')
    return value


def _positive(doc: dict[str, Any], key: str, default: float, path: Path) -> float:
    value = float(_typed(doc, key, (int, float), default, path))
    if not value > 0:
        raise ConfigError(path, key, f'must be positive, got {value}')
    return value
