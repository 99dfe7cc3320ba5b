"""Render a scenario into a dataset folder: the bag, the cameras, the map and its pose, the mocap.

The bag holds, in time order, the MAV camera's frames (``sensor_msgs/Image``, mono8 or rgb8,
with lens distortion) and their ``CameraInfo``, and the mocap poses of the MAV body in the mocap
frame (``geometry_msgs/PoseStamped`` at ``mocap_rate_hz``, stamped on the mocap clock). The map
image is a distortion-free view by cam1 from the map pose. Everything is a function of the
scenario and its seed, so the same manifest renders the same bag.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math
from pathlib import Path
import shutil
import time

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.map_view import MapView
from feature_localizer.core.prior import nadir_camera_pose
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.io.bag_writer import BagWriter
from feature_localizer.io.dataset import (
    DEFAULT_IMAGE_TOPIC,
    DEFAULT_MOCAP_TOPIC,
    write_dataset_files,
)
from feature_localizer.sample_data import FILES, sample_path
from feature_localizer.sim.camera_renderer import CameraRenderer
from feature_localizer.sim.plane_view import GroundTexture
from feature_localizer.sim.scenario import Scenario


@dataclass(frozen=True)
class FlightReport:
    """What `write_flight` wrote, and how fast."""

    frames: int
    mocap_poses: int
    seconds: float

    @property
    def frames_per_second(self) -> float:
        """Frames rendered and written per wall-clock second."""
        return self.frames / self.seconds if self.seconds > 0 else math.inf


#: Topics of the simulated IMU and rangefinder.
IMU_TOPIC, RANGE_TOPIC = '/imu', '/range'


def load_texture(scenario: Scenario) -> GroundTexture:
    """Load the scenario's ground texture (a sample-data name or an image path)."""
    spec = scenario.texture
    path = sample_path(spec.image) if spec.image in FILES else Path(spec.image)
    image = cv2.imread(str(path), cv2.IMREAD_COLOR if spec.color else cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise ValueError(f'{path}: missing or not an image (scenario texture.image)')
    return GroundTexture(np.asarray(image, np.uint8), spec.gsd_m, border=spec.border)


def map_pose(scenario: Scenario) -> RigidTransform:
    """``T_world_cam1``: nadir, image top at ``yaw_deg`` from world +y, at ``height_m``."""
    spec = scenario.map
    return nadir_camera_pose(spec.centre_xy[0], spec.centre_xy[1], spec.height_m, spec.yaw_deg)


def frame_times(scenario: Scenario) -> NDArray[np.float64]:
    """Flight times (s from the start) of the camera frames."""
    return np.arange(0.0, scenario.duration_s + 1e-9, 1.0 / scenario.camera_rate_hz)


def mocap_times(scenario: Scenario) -> NDArray[np.float64]:
    """Flight times (s from the start) of the mocap samples."""
    return np.arange(0.0, scenario.duration_s + 1e-9, 1.0 / scenario.mocap_rate_hz)


class FrameRenderer:
    """The MAV camera's frames of a scenario, with its sensor effects."""

    def __init__(self, scenario: Scenario, texture: GroundTexture) -> None:
        self.scenario = scenario
        self.renderer = CameraRenderer(texture, scenario.camera)
        self.rng = np.random.default_rng(scenario.seed)

    def camera_pose(self, t: float) -> RigidTransform:
        """``T_world_cam0`` at flight time ``t``."""
        return self.scenario.trajectory.pose(t) @ self.scenario.mocap.T_body_cam

    def frame(self, t: float) -> NDArray[np.uint8]:
        """Render the frame exposed around ``t``: blur over the exposure, gain, noise, 8-bit."""
        sensor = self.scenario.sensor
        if sensor.blur_samples > 1 and sensor.exposure_s > 0:
            offsets = np.linspace(-0.5, 0.5, sensor.blur_samples) * sensor.exposure_s
            light = np.mean([self.renderer.render(self.camera_pose(t + dt)).astype(np.float32)
                             for dt in offsets], axis=0)
        else:
            light = self.renderer.render(self.camera_pose(t)).astype(np.float32)
        gain = 1.0 + sensor.gain_amplitude * math.sin(2 * math.pi * t / sensor.gain_period_s)
        light *= gain
        if sensor.noise_sigma > 0:
            light += sensor.noise_sigma * self.rng.standard_normal(light.shape, np.float32)
        frame: NDArray[np.uint8] = np.clip(np.rint(light), 0, 255).astype(np.uint8)
        return frame


def render_map(scenario: Scenario, texture: GroundTexture) -> MapView:
    """Render the map image by cam1 from the map pose (no noise: a map is a clean reference)."""
    T_world_map = map_pose(scenario)
    image = CameraRenderer(texture, scenario.map_camera).render(T_world_map)
    return MapView(another_day(image, scenario), scenario.map_camera, T_world_map)


def another_day(image: NDArray[np.uint8], scenario: Scenario) -> NDArray[np.uint8]:
    """Relight the map as on another day: gain, gamma, a west–east shading ramp (`MapSpec`)."""
    spec = scenario.map
    if spec.gain == 1.0 and spec.gamma == 1.0 and spec.shading == 0.0:
        return image
    light = spec.gain * (image.astype(np.float32) / 255.0) ** spec.gamma * 255.0
    ramp = np.linspace(1.0 - spec.shading, 1.0 + spec.shading, image.shape[1], dtype=np.float32)
    light *= ramp.reshape((1, -1) + (1,) * (image.ndim - 2))
    return np.asarray(np.clip(np.rint(light), 0, 255), np.uint8)


@dataclass(frozen=True)
class InertialSamples:
    """What the scenario's IMU and rangefinder measure (`SensorSpec`), seeded."""

    scenario: Scenario

    def imu(self) -> list[tuple[float, RigidTransform]]:
        """(flight time, measured body attitude) at the IMU's rate: bias and noise on tilt."""
        sensor = self.scenario.sensor
        if sensor.imu_rate_hz <= 0:
            return []
        rng = np.random.default_rng(self.scenario.seed + 101)
        axis = rng.uniform(0, 2 * math.pi)
        bias = _tilt_rotation(axis, sensor.imu_bias_deg)
        out = []
        for t in np.arange(0.0, self.scenario.duration_s + 1e-9, 1.0 / sensor.imu_rate_hz):
            T = self.scenario.trajectory.pose(float(t))
            noise = _tilt_rotation(rng.uniform(0, 2 * math.pi),
                                   abs(rng.normal(0.0, sensor.imu_noise_deg)) * math.sqrt(2))
            out.append((float(t), RigidTransform.from_rotation_translation(
                noise @ bias @ T.R, T.t)))
        return out

    def ranges(self) -> list[tuple[float, float]]:
        """(flight time, measured distance along the body's −z axis to the ground)."""
        sensor = self.scenario.sensor
        if sensor.range_rate_hz <= 0:
            return []
        rng = np.random.default_rng(self.scenario.seed + 202)
        out = []
        for t in np.arange(0.0, self.scenario.duration_s + 1e-9, 1.0 / sensor.range_rate_hz):
            T = self.scenario.trajectory.pose(float(t))
            true = float(T.t[2]) / float(T.R[2, 2])
            sigma = sensor.range_noise_m + sensor.range_noise_rel * true
            out.append((float(t), true + float(rng.normal(0.0, sigma))))
        return out


def _tilt_rotation(axis_angle: float, angle_deg: float) -> NDArray[np.float64]:
    axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0]) * math.radians(angle_deg)
    R, _ = cv2.Rodrigues(axis)
    return np.asarray(R, np.float64)


def write_flight(scenario: Scenario, out: Path, bag_format: str = 'mcap',
                 progress: Callable[[int, int], None] | None = None) -> FlightReport:
    """Write the dataset folder of ``scenario`` to ``out`` (which must not hold a bag yet).

    ``progress(done, total)`` is called after every frame.
    """
    started = time.perf_counter()
    texture = load_texture(scenario)
    map_view = render_map(scenario, texture)
    image_topic = scenario.image_topic or DEFAULT_IMAGE_TOPIC
    info_topic = image_topic.rsplit('/', 1)[0] + '/camera_info'
    mocap_topic = scenario.mocap.topic or DEFAULT_MOCAP_TOPIC
    write_dataset_files(out, scenario.camera, image_topic, map_view, scenario.mocap,
                        extra={'scenario': scenario.document})
    bag_path = out / ('bag.bag' if bag_format == 'ros1' else 'bag')
    frames = FrameRenderer(scenario, texture)
    T_mocap_world = scenario.mocap.T_world_mocap.inverse()
    start_ns = round(scenario.start_time_s * 1e9)
    offset_ns = round(scenario.mocap.time_offset_s * 1e9)
    poses = mocap_times(scenario)
    times = frame_times(scenario)
    encoding = 'rgb8' if scenario.texture.color else 'mono8'
    try:
        with BagWriter(bag_path, bag_format) as bag:
            def write_mocap(j: int) -> None:
                stamp = start_ns + round(poses[j] * 1e9) + offset_ns
                T_mocap_body = T_mocap_world @ scenario.trajectory.pose(float(poses[j]))
                bag.write(mocap_topic, stamp, bag.build.pose_stamped(stamp, 'mocap',
                                                                     T_mocap_body))

            sensor = scenario.sensor
            inertial = sorted(
                [(start_ns + round(t * 1e9), 'imu', T) for t, T in InertialSamples(
                    scenario).imu()]
                + [(start_ns + round(t * 1e9), 'range', d) for t, d in InertialSamples(
                    scenario).ranges()], key=lambda event: event[0])
            next_inertial = 0

            def write_inertial(event: tuple[int, str, object]) -> None:
                stamp, kind, value = event
                if kind == 'imu':
                    assert isinstance(value, RigidTransform)
                    variance = math.radians(math.hypot(sensor.imu_noise_deg,
                                                       sensor.imu_bias_deg)) ** 2
                    bag.write(IMU_TOPIC, stamp, bag.build.imu(stamp, 'base_link', value.quat_xyzw,
                                                              variance))
                else:
                    assert isinstance(value, float)
                    bag.write(RANGE_TOPIC, stamp, bag.build.range(stamp, 'base_link', value,
                                                                  0.1, sensor.range_max_m))

            next_pose = 0
            for index, t in enumerate(times):
                stamp = start_ns + round(t * 1e9)
                # in bag-time order: the mocap poses stamped (on the mocap clock) up to this frame
                while (next_pose < len(poses)
                       and start_ns + round(poses[next_pose] * 1e9) + offset_ns <= stamp):
                    write_mocap(next_pose)
                    next_pose += 1
                while next_inertial < len(inertial) and inertial[next_inertial][0] <= stamp:
                    write_inertial(inertial[next_inertial])
                    next_inertial += 1
                image = frames.frame(float(t))
                if encoding == 'rgb8':
                    image = np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2RGB), np.uint8)
                bag.write(image_topic, stamp, bag.build.image(stamp, 'cam0', image, encoding))
                bag.write(info_topic, stamp, bag.build.camera_info(stamp, 'cam0',
                                                                   scenario.camera))
                if progress is not None:
                    progress(index + 1, len(times))
            for j in range(next_pose, len(poses)):
                write_mocap(j)
            for event in inertial[next_inertial:]:
                write_inertial(event)
    except BaseException:
        remove_bag(bag_path)
        raise
    return FlightReport(len(times), len(poses), time.perf_counter() - started)


def remove_bag(bag_path: Path) -> None:
    """Remove a bag (directory or file) if there is one: a half-written or replaced one."""
    if bag_path.is_dir():
        shutil.rmtree(bag_path, ignore_errors=True)
    else:
        bag_path.unlink(missing_ok=True)
