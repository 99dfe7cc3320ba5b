"""An IMU's attitude and a rangefinder's distance as hints for flight mode's prior.

Conventions (those of ``sensor_msgs/Imu`` and ``sensor_msgs/Range`` as a MAV's autopilot
publishes them): the IMU's orientation is the body's (REP 103: x forward, y left, z up) in the
world frame, quaternion ``[x, y, z, w]``; only its roll and pitch are used (its yaw drifts and is
not referenced to the map). The rangefinder sits at the body's origin looking along the body's
−z axis and measures the distance to the ground along it. ``T_body_cam`` brings both to the
camera. A bad sample (zero or non-finite quaternion, negative, non-finite or out-of-range
distance) is refused with its reason and counted, never used.
"""

from __future__ import annotations

from bisect import bisect_left
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from feature_localizer.core.flight import Hints
from feature_localizer.core.prior import PriorError
from feature_localizer.core.rigid_transform import FloatArray, quat_xyzw_to_matrix, RigidTransform


def body_attitude(quat_xyzw: ArrayLike) -> FloatArray:
    """Return the body's rotation from an IMU quaternion; PriorError if zero or not finite."""
    q = np.asarray(quat_xyzw, np.float64).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise PriorError('IMU orientation is not a finite quaternion')
    if np.linalg.norm(q) < 1e-6:
        raise PriorError('IMU orientation is a zero quaternion (no attitude)')
    return quat_xyzw_to_matrix(q / np.linalg.norm(q))


def camera_height(distance_m: float, R_world_body: FloatArray, T_body_cam: RigidTransform,
                  min_range_m: float = 0.0, max_range_m: float = float('inf')) -> float:
    """Return the camera's height from a rangefinder distance along the body's −z axis.

    Raises
    ------
    PriorError
        If the distance is not finite, not positive, outside the sensor's range, or the body is
        tilted so far its rangefinder does not look down.

    """
    if not np.isfinite(distance_m) or distance_m <= 0:
        raise PriorError(f'range {distance_m!r} m is not a positive distance')
    if not min_range_m <= distance_m <= max_range_m:
        raise PriorError(f"range {distance_m:.3f} m is outside the sensor's "
                         f'[{min_range_m:g}, {max_range_m:g}] m')
    down = float(R_world_body[2, 2])  # cosine between the body's −z and straight down
    if down < 0.2:
        raise PriorError('the rangefinder does not look at the ground (body tilted > 78°)')
    body_height = distance_m * down
    return body_height + float((R_world_body @ T_body_cam.t)[2])


@dataclass
class SensorBuffer:
    """Recent IMU attitudes and ranges by stamp; `hints` gives a frame's.

    Attributes
    ----------
    T_body_cam : RigidTransform
    sigma_tilt_deg : float
        Standard deviation given to the IMU's tilt.
    range_sigma_m, range_sigma_rel : float
        Standard deviation of a range: ``range_sigma_m + range_sigma_rel · distance``.
    max_age_s : float
        A sample further than this from a frame's stamp is not used for it.
    horizon_s : float, optional
        Keep only the samples at most this far behind the newest (a node's bounded memory;
        None keeps all, as an evaluation that reads a whole bag first needs).

    """

    T_body_cam: RigidTransform = field(default_factory=RigidTransform.identity)
    sigma_tilt_deg: float = 2.0
    range_sigma_m: float = 0.02
    range_sigma_rel: float = 0.02
    max_age_s: float = 0.1
    horizon_s: float | None = None
    refused: dict[str, int] = field(default_factory=dict)
    _imu_stamps: list[float] = field(default_factory=list)
    _imu: list[FloatArray] = field(default_factory=list)
    _range_stamps: list[float] = field(default_factory=list)
    _range: list[float] = field(default_factory=list)

    @property
    def kinds(self) -> tuple[str, ...]:
        """Which sensors gave samples: ``imu``, ``range``."""
        return (('imu',) if self._imu else ()) + (('range',) if self._range else ())

    def add_imu(self, stamp: float, quat_xyzw: ArrayLike) -> bool:
        """Add an IMU attitude; False (and counted) if refused."""
        try:
            R = body_attitude(quat_xyzw)
        except PriorError as err:
            self._refuse(f'imu: {err}')
            return False
        self._insert(self._imu_stamps, self._imu, stamp, R)
        return True

    def add_range(self, stamp: float, distance_m: float, min_range_m: float = 0.0,
                  max_range_m: float = float('inf')) -> bool:
        """Add a range (checked against the sensor's limits); False (and counted) if refused."""
        if not np.isfinite(distance_m) or distance_m <= 0:
            self._refuse(f'range: {distance_m!r} m is not a positive distance')
            return False
        if not min_range_m <= distance_m <= max_range_m:
            self._refuse("range: outside the sensor's limits")
            return False
        self._insert(self._range_stamps, self._range, stamp, float(distance_m))
        return True

    def _insert(self, stamps: list[float], values: list[Any], stamp: float, value: Any) -> None:
        """Insert a sample in stamp order; drop what falls behind the horizon.

        With a horizon, a sample that is itself behind it means the stream went back in time
        (a looping replay, a clock reset): the older timeline is dropped.
        """
        if self.horizon_s is not None and stamps and stamp < stamps[-1] - self.horizon_s:
            stamps.clear()
            values.clear()
        at = bisect_left(stamps, stamp)
        stamps.insert(at, stamp)
        values.insert(at, value)
        if self.horizon_s is not None:
            old = bisect_left(stamps, stamps[-1] - self.horizon_s)
            del stamps[:old], values[:old]

    def hints(self, stamp: float) -> Hints | None:
        """Return the hints for a frame at ``stamp``, or None when no sample is near it."""
        i = _nearest(self._imu_stamps, stamp, self.max_age_s)
        if i is None:  # a range needs the attitude to become a height
            return None
        imu = self._imu[i]
        R_world_cam = imu @ self.T_body_cam.R
        j = _nearest(self._range_stamps, stamp, self.max_age_s)
        height = sigma = None
        if j is not None:
            distance = self._range[j]
            try:
                height = camera_height(distance, imu, self.T_body_cam)
                sigma = self.range_sigma_m + self.range_sigma_rel * distance
            except PriorError as err:
                self._refuse(f'range: {err}')
        if height is None or sigma is None:
            return Hints(R_world_cam, self.sigma_tilt_deg)
        return Hints(R_world_cam, self.sigma_tilt_deg, height, sigma)

    def _refuse(self, reason: str) -> None:
        self.refused[reason] = self.refused.get(reason, 0) + 1


def _nearest(stamps: list[float], stamp: float, max_age_s: float) -> int | None:
    if not stamps:
        return None
    i = bisect_left(stamps, stamp)
    best = min((j for j in (i - 1, i) if 0 <= j < len(stamps)),
               key=lambda j: abs(stamps[j] - stamp))
    return best if abs(stamps[best] - stamp) <= max_age_s else None
