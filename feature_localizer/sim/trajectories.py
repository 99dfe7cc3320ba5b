"""MAV body trajectories of the thesis's experiments, as smooth functions of time.

The body frame is REP 103's (x forward, y left, z up); a pose is ``T_world_body``. Attitude is
yaw about world z, then pitch, then roll (``R = Rz(yaw) · Ry(pitch) · Rx(roll)``). Every
trajectory is a pure function of time, so mocap at 120 Hz and camera frames at 20 Hz sample the
same motion, and a motion-blurred frame can integrate it over the exposure.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from feature_localizer.core.rigid_transform import RigidTransform


def attitude(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation ``Rz(yaw) · Ry(pitch) · Rx(roll)``, angles in radians."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@dataclass(frozen=True)
class Trajectory:
    """A body trajectory: ``pose(t)`` for ``0 <= t <= duration`` seconds."""

    name: str
    duration: float
    pose_at: Callable[[float], RigidTransform]

    def pose(self, t: float) -> RigidTransform:
        """``T_world_body`` at time ``t`` (clamped to the trajectory's span)."""
        return self.pose_at(min(max(t, 0.0), self.duration))


def hover_rotate(duration: float, height: float = 1.0, turns: float = 3.0,
                 centre: tuple[float, float] = (0.0, 0.0), drift: float = 0.03,
                 tilt_deg: float = 2.0) -> Trajectory:
    """Hover at ``height`` over ``centre`` and yaw ``turns`` full turns at constant rate.

    The hover is not perfect: the position drifts by up to ``drift`` metres and roll/pitch
    wobble by up to ``tilt_deg``, slowly, as a position-controlled MAV does.
    """
    tilt = math.radians(tilt_deg)

    def pose(t: float) -> RigidTransform:
        w = 2 * math.pi * t
        position = [centre[0] + drift * math.sin(w / 7.3), centre[1] + drift * math.sin(w / 9.1),
                    height + 0.5 * drift * math.sin(w / 5.9)]
        R = attitude(tilt * math.sin(w / 3.7), tilt * math.sin(w / 4.3),
                     2 * math.pi * turns * t / duration)
        return RigidTransform.from_rotation_translation(R, position)

    return Trajectory('hover_rotate', duration, pose)


def z_sweep(duration: float, z_min: float = 0.3, z_max: float = 2.4,
            centre: tuple[float, float] = (0.0, 0.0), yaw_deg: float = 0.0) -> Trajectory:
    """Rise from ``z_min`` to ``z_max`` and descend again, smoothly, with no other motion."""
    yaw = math.radians(yaw_deg)
    R = attitude(0.0, 0.0, yaw)

    def pose(t: float) -> RigidTransform:
        u = 0.5 - 0.5 * math.cos(2 * math.pi * t / duration)
        return RigidTransform.from_rotation_translation(
            R, [centre[0], centre[1], z_min + (z_max - z_min) * u])

    return Trajectory('z_sweep', duration, pose)


def survey(duration: float, height: float = 1.0, width: float = 1.2, length: float = 0.9,
           lanes: int = 4, centre: tuple[float, float] = (0.0, 0.0),
           max_tilt_deg: float = 10.0) -> Trajectory:
    """Lawn-mower flight: ``lanes`` passes of ``width`` metres along x over ``length`` in y.

    The MAV faces along each pass; between passes it side-steps to the next lane while yawing
    through 180° (always to the left). Pitch follows each pass's acceleration and braking, roll
    the side-step, plus a small gust wobble; together they stay within ``max_tilt_deg``.
    """
    if lanes < 1:
        raise ValueError('survey: lanes must be at least 1')
    tilt = math.radians(max_tilt_deg)
    period = duration / lanes
    y_step = length / (lanes - 1) if lanes > 1 else 0.0

    def pose(t: float) -> RigidTransform:
        lane = min(int(t / period), lanes - 1)
        u = (t - lane * period) / period
        direction = 1.0 if lane % 2 == 0 else -1.0
        y_lane = centre[1] - length / 2 + lane * y_step
        last = lane == lanes - 1
        if last or u < SURVEY_PASS_FRACTION:
            progress = u if last else u / SURVEY_PASS_FRACTION
            x = centre[0] + direction * width * (_smooth(progress) - 0.5)
            y, yaw = y_lane, math.pi * lane
            pitch, roll = 0.8 * tilt * math.sin(2 * math.pi * progress), 0.0
        else:
            v = (u - SURVEY_PASS_FRACTION) / (1 - SURVEY_PASS_FRACTION)
            x = centre[0] + direction * width * 0.5
            y, yaw = y_lane + y_step * _smooth(v), math.pi * (lane + _smooth(v))
            pitch, roll = 0.0, 0.8 * tilt * math.sin(2 * math.pi * v)
        gust = 0.15 * tilt
        R = attitude(roll + gust * math.sin(2.1 * t), pitch + gust * math.sin(1.7 * t), yaw)
        return RigidTransform.from_rotation_translation(
            R, [x, y, height + 0.03 * math.sin(0.9 * t)])

    return Trajectory('survey', duration, pose)


def envelope(duration: float, z_start: float = 416.0, z_end: float = 52.0, turns: float = 2.25,
             radius: float = 30.0, max_tilt_deg: float = 20.0, high_tilt_deg: float = 8.0,
             centre: tuple[float, float] = (0.0, 0.0)) -> Trajectory:
    """Descend from ``z_start`` to ``z_end`` at a constant rate of log-height, yawing ``turns``.

    The scale change therefore sweeps evenly in log. The MAV circles ``radius`` metres around
    ``centre`` once; its tilt swings with a 10 s period in a direction that turns every 7 s, up
    to ``high_tilt_deg`` at the start and ``max_tilt_deg`` from half-way down (up high a tilt
    looks far off the map).
    """
    if z_start <= 0 or z_end <= 0:
        raise ValueError('envelope: heights must be positive')

    def pose(t: float) -> RigidTransform:
        u = t / duration
        z = z_start * (z_end / z_start) ** u
        angle = 2 * math.pi * u
        x, y = centre[0] + radius * math.sin(angle), centre[1] + radius * (1 - math.cos(angle))
        amplitude = math.radians(high_tilt_deg + (max_tilt_deg - high_tilt_deg)
                                 * min(1.0, 2 * u))
        tilt = amplitude * abs(math.sin(2 * math.pi * t / 10.0))
        direction = 2 * math.pi * t / 7.0
        R = attitude(tilt * math.cos(direction), tilt * math.sin(direction),
                     math.pi / 2 + 2 * math.pi * turns * _smooth(u))
        return RigidTransform.from_rotation_translation(R, [x, y, z])

    return Trajectory('envelope', duration, pose)


#: Share of each survey lane's time spent on the pass itself (the rest is the side-step).
SURVEY_PASS_FRACTION = 0.8


def _smooth(u: float) -> float:
    """Cosine ease from 0 to 1 over ``0 <= u <= 1`` (zero velocity at both ends)."""
    return 0.5 - 0.5 * math.cos(math.pi * u)


@dataclass(frozen=True)
class Vibration:
    """A multirotor's jitter about its flight path: RMS of each axis, and its frequency band.

    Tilt (roll and pitch, each), yaw and position (each axis) jitter between ``min_hz`` and
    ``max_hz``. All zero: none.
    """

    tilt_rms_deg: float = 0.0
    yaw_rms_deg: float = 0.0
    position_rms_m: float = 0.0
    min_hz: float = 0.3
    max_hz: float = 12.0

    def __post_init__(self) -> None:
        """Refuse negative amplitudes and an empty band."""
        if min(self.tilt_rms_deg, self.yaw_rms_deg, self.position_rms_m) < 0:
            raise ValueError('vibration: RMS values must be ≥ 0')
        if not 0 < self.min_hz < self.max_hz:
            raise ValueError(f'vibration: need 0 < min_hz < max_hz, got {self.min_hz:g} and '
                             f'{self.max_hz:g}')

    @property
    def active(self) -> bool:
        """Whether it moves anything."""
        return max(self.tilt_rms_deg, self.yaw_rms_deg, self.position_rms_m) > 0


#: Sinusoids summed for each axis of a `Vibration`.
VIBRATION_COMPONENTS = 24
#: Mixed into a scenario's seed for its vibration, so that it draws other numbers than the
#: sensor noise of the same seed.
VIBRATION_STREAM = 0x76696272


def vibrating(base: Trajectory, vibration: Vibration, seed: int) -> Trajectory:
    """Return ``base`` with ``vibration`` on top: attitude in the body frame, position in world.

    Each of the six axes is a sum of `VIBRATION_COMPONENTS` sinusoids of random frequency
    (uniform in the band) and phase, amplitudes falling as f^-1/2 (more sway than buzz) and
    scaled to the axis's RMS: the spectral representation of a stationary random process
    (Shinozuka & Deodatis 1991, "Simulation of stochastic processes by spectral
    representation"), so the motion stays a pure function of time (`Trajectory`) and every
    sensor samples the same jitter. The same ``seed`` gives the same jitter (a stream of its
    own: `VIBRATION_STREAM`).
    """
    rng = np.random.default_rng([VIBRATION_STREAM, seed])
    frequencies = rng.uniform(vibration.min_hz, vibration.max_hz, (6, VIBRATION_COMPONENTS))
    phases = rng.uniform(0.0, 2 * math.pi, (6, VIBRATION_COMPONENTS))
    shape = 1.0 / np.sqrt(frequencies)
    # a sinusoid's mean square is half its amplitude's square
    unit = shape / np.sqrt(np.sum(shape ** 2, axis=1, keepdims=True) / 2)
    rms = np.array([math.radians(vibration.tilt_rms_deg)] * 2
                   + [math.radians(vibration.yaw_rms_deg)] + [vibration.position_rms_m] * 3)
    amplitudes = unit * rms[:, None]

    def pose(t: float) -> RigidTransform:
        roll, pitch, yaw, *shift = np.sum(
            amplitudes * np.sin(2 * math.pi * frequencies * t + phases), axis=1)
        T = base.pose(t)
        return RigidTransform.from_rotation_translation(T.R @ attitude(roll, pitch, yaw),
                                                        T.t + np.asarray(shift))

    return Trajectory(base.name, base.duration, pose)


TRAJECTORIES: dict[str, Callable[..., Trajectory]] = {
    'hover_rotate': hover_rotate, 'z_sweep': z_sweep, 'survey': survey, 'envelope': envelope}


def make_trajectory(kind: str, duration: float, params: Mapping[str, Any]) -> Trajectory:
    """Make the trajectory ``kind`` of `TRAJECTORIES` with ``params`` (refused if unknown)."""
    factory = TRAJECTORIES.get(kind)
    if factory is None:
        raise ValueError(f"unknown trajectory '{kind}'; known: {', '.join(TRAJECTORIES)}")
    try:
        return factory(duration, **params)
    except TypeError as err:
        raise ValueError(f"trajectory '{kind}': {err}") from None
