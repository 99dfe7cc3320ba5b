"""What flight mode knows about a frame before it looks: a prior pose with its uncertainty.

A `Prior` is a predicted camera pose with standard deviations for horizontal position, height,
heading (yaw, the image x axis on the ground) and tilt (the optical axis from nadir). It comes
from the localizer's own past fixes (`TrackPredictor`: constant velocity and turn rate),
from an initial pose someone gave, and is sharpened by sensors: an IMU's attitude replaces its
tilt, a rangefinder's height its height (`Prior.with_attitude`, `Prior.with_height`). A prior
only steers matching (where to look, how to warp) and gates the result; the published pose is
the measurement's.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import cv2
import numpy as np

from feature_localizer.core.fix_velocity import angular_velocity_world
from feature_localizer.core.ground_truth import heading_deg, wrap_deg
from feature_localizer.core.rigid_transform import FloatArray, RigidTransform

#: Largest tilt of a usable prior, degrees (beyond it the view reaches the horizon).
MAX_PRIOR_TILT_DEG = 60.0


class PriorError(ValueError):
    """A prior that cannot be used, and why."""


def tilt_deg(T_world_cam: RigidTransform) -> float:
    """Angle between a camera's optical axis and straight down, degrees."""
    return math.degrees(math.acos(float(np.clip(-T_world_cam.R[2, 2], -1.0, 1.0))))


def rotation_about_z(angle_deg: float) -> FloatArray:
    """Rotation about the world's z axis (up) by ``angle_deg``."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


#: Optical frame of a nadir camera whose image top points along world +y (north up).
NADIR = np.diag([1.0, -1.0, -1.0])


def nadir_camera_pose(x: float, y: float, height: float, yaw_deg: float = 0.0) -> RigidTransform:
    """``T_world_cam`` of a camera looking straight down, image top ``yaw_deg`` from north."""
    return RigidTransform.from_rotation_translation(rotation_about_z(yaw_deg) @ NADIR,
                                                    [x, y, height])


@dataclass(frozen=True)
class Prior:
    """A predicted camera pose (world frame) and its standard deviations.

    Raises
    ------
    PriorError
        If a value is not finite, a deviation not positive, the camera not above the ground
        or looking more than `MAX_PRIOR_TILT_DEG` away from nadir.

    """

    T_world_cam: RigidTransform
    sigma_xy_m: float
    sigma_z_m: float
    sigma_yaw_deg: float
    sigma_tilt_deg: float
    #: Where it came from: ``track``, ``initial_pose``, ``truth+error`` (experiments), with
    #: ``+imu`` / ``+range`` when a sensor refined it.
    source: str = 'track'
    #: How many times `Inflation` widened the track model's σ of horizontal position, height,
    #: yaw and tilt (1: not at all, or a sensor's σ replaced the model's).
    widening: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        """Refuse a prior nobody can use."""
        values = np.concatenate([self.T_world_cam.t, self.T_world_cam.R.ravel(),
                                 [self.sigma_xy_m, self.sigma_z_m, self.sigma_yaw_deg,
                                  self.sigma_tilt_deg]])
        if not np.all(np.isfinite(values)):
            raise PriorError('the prior has a value that is not finite')
        if min(self.sigma_xy_m, self.sigma_z_m, self.sigma_yaw_deg, self.sigma_tilt_deg) <= 0:
            raise PriorError("the prior's standard deviations must be positive")
        if self.height_m <= 0:
            raise PriorError(f'the prior puts the camera at height {self.height_m:.3g} m: '
                             'not above the ground')
        if self.tilt_deg > MAX_PRIOR_TILT_DEG:
            raise PriorError(f"the prior's camera is tilted {self.tilt_deg:.0f}° from nadir "
                             f'(at most {MAX_PRIOR_TILT_DEG:.0f}°)')

    @property
    def height_m(self) -> float:
        """Predicted height above the ground, m."""
        return float(self.T_world_cam.t[2])

    @property
    def yaw_deg(self) -> float:
        """Predicted heading (`ground_truth.heading_deg`)."""
        return heading_deg(self.T_world_cam)

    @property
    def tilt_deg(self) -> float:
        """Predicted tilt from nadir, degrees."""
        return tilt_deg(self.T_world_cam)

    @property
    def covariance_xyz_yaw(self) -> FloatArray:
        """Diagonal covariance of x, y, z (m²) and yaw (rad²)."""
        return np.diag([self.sigma_xy_m ** 2, self.sigma_xy_m ** 2, self.sigma_z_m ** 2,
                        math.radians(self.sigma_yaw_deg) ** 2])

    def with_attitude(self, R_world_cam: FloatArray, sigma_tilt_deg: float) -> Prior:
        """Return the same prior with its tilt (roll and pitch) from an attitude sensor.

        The prior keeps its heading: an IMU's yaw drifts and is not referenced to the map.
        """
        R = np.asarray(R_world_cam, np.float64)
        turned = rotation_about_z(wrap_deg(self.yaw_deg - heading_deg(
            RigidTransform.from_rotation_translation(R, np.zeros(3))))) @ R
        return replace(self, T_world_cam=RigidTransform.from_rotation_translation(
            turned, self.T_world_cam.t), sigma_tilt_deg=sigma_tilt_deg,
            source=self._with_source('imu'), widening=(*self.widening[:3], 1.0))

    def with_height(self, height_m: float, sigma_m: float) -> Prior:
        """Return the same prior at a measured height (a rangefinder's), if that is sharper."""
        if sigma_m >= self.sigma_z_m:
            return self
        t = self.T_world_cam.t.copy()
        t[2] = height_m
        return replace(self, T_world_cam=RigidTransform.from_rotation_translation(
            self.T_world_cam.R, t), sigma_z_m=sigma_m, source=self._with_source('range'),
            widening=(self.widening[0], 1.0, *self.widening[2:]))

    def _with_source(self, sensor: str) -> str:
        return self.source if sensor in self.source.split('+') else f'{self.source}+{sensor}'

    def describe(self) -> str:
        """One line: where the prior puts the camera and how sure it is."""
        x, y, z = self.T_world_cam.t
        return (f'{self.source}: ({x:.3f}, {y:.3f}, {z:.3f}) m ± {self.sigma_xy_m:.3f}/'
                f'{self.sigma_z_m:.3f} m, yaw {self.yaw_deg:.1f}° ± {self.sigma_yaw_deg:.1f}°, '
                f'tilt {self.tilt_deg:.1f}° ± {self.sigma_tilt_deg:.1f}°')


#: A given pose's uncertainty where its giver states none: share of its height in position and
#: height, and degrees of yaw and tilt.
GIVEN_SIGMA_REL_HEIGHT, GIVEN_SIGMA_YAW_DEG, GIVEN_SIGMA_TILT_DEG = 0.1, 15.0, 10.0


def given_prior(T_world_cam: RigidTransform, covariance: FloatArray | None = None,
                source: str = 'initial_pose') -> Prior:
    """Return the prior of a pose someone gave (a command's option, a node's parameter or topic).

    ``covariance`` is a 6×6 in ROS's layout (x, y, z, then rotation about the world x, y, z
    axes, as ``geometry_msgs/PoseWithCovariance``): σ xy from the larger of x and y, σ z, σ yaw
    from the rotation about z, σ tilt from the larger of the rotations about x and y. A
    variance that is not positive and finite (RViz's "2D Pose Estimate" leaves z, roll and
    pitch at 0) takes the default: `GIVEN_SIGMA_REL_HEIGHT` of the height, `GIVEN_SIGMA_YAW_DEG`,
    `GIVEN_SIGMA_TILT_DEG`.

    Raises
    ------
    PriorError
        As `Prior` does (not above the ground, too tilted, not finite).

    """
    height = abs(float(T_world_cam.t[2]))
    sigmas = [GIVEN_SIGMA_REL_HEIGHT * height, GIVEN_SIGMA_REL_HEIGHT * height,
              GIVEN_SIGMA_YAW_DEG, GIVEN_SIGMA_TILT_DEG]
    if covariance is not None:
        variances = np.diag(np.asarray(covariance, np.float64).reshape(6, 6))
        stated = [max(variances[0], variances[1]), variances[2],
                  math.degrees(1.0) ** 2 * variances[5],
                  math.degrees(1.0) ** 2 * max(variances[3], variances[4])]
        sigmas = [math.sqrt(v) if math.isfinite(v) and v > 0 else default
                  for v, default in zip(stated, sigmas, strict=True)]
    if height == 0:
        sigmas = [max(sigma, 1e-3) for sigma in sigmas]  # refused below for its height
    sigma_xy, sigma_z, sigma_yaw, sigma_tilt = sigmas
    return Prior(T_world_cam, sigma_xy, sigma_z, sigma_yaw, sigma_tilt, source)


def innovation(prior: Prior, T_world_cam: RigidTransform, covariance: FloatArray) -> float:
    """Squared Mahalanobis distance of a measured pose from the prior (x, y, z, yaw).

    ``covariance`` is the measurement's 6×6 (`pose_refinement`); its x, y, z and rotation
    about world z are compared with the prior's, their covariances summed.
    """
    difference, total = _against_prior(prior, T_world_cam, covariance)
    return float(difference @ np.linalg.solve(total, difference))


def _against_prior(prior: Prior, T_world_cam: RigidTransform, covariance: FloatArray
                   ) -> tuple[FloatArray, FloatArray]:
    """Return a measured pose's difference from the prior, and the difference's covariance.

    The difference is in x, y, z (m) and yaw (rad); its 4×4 covariance is the prior's plus
    the measurement's (of its 6×6, `pose_refinement`).
    """
    difference = np.concatenate([T_world_cam.t - prior.T_world_cam.t,
                                 [math.radians(wrap_deg(heading_deg(T_world_cam)
                                                        - prior.yaw_deg))]])
    measured = np.asarray(covariance, np.float64)[np.ix_([0, 1, 2, 5], [0, 1, 2, 5])]
    return difference, prior.covariance_xyz_yaw + measured


@dataclass(frozen=True)
class MotionModel:
    """How fast a prediction from past fixes loses its certainty.

    Attributes
    ----------
    accel_sigma_m_s2 : float
        Unmodelled acceleration (the prediction keeps the last velocity), m/s².
    yaw_accel_sigma_deg_s2, tilt_accel_sigma_deg_s2 : float
        Unmodelled angular acceleration about the vertical and about a horizontal axis
        (the prediction keeps the last turn rate), deg/s². With a turn rate known, the tilt
        is as sure as its floor for a few frames, not 2° more a frame of a 30 Hz camera:
        the window of a prior-aided detection on survey_30hz shrank from about 95 to 55 map
        pixels, and ORB's guided match from 56 to 36 ms (median).
    tilt_rate_sigma_deg_s : float
        How fast the tilt may change when no turn rate is known (one fix: the prediction
        keeps its tilt), deg/s.
    tilt_turn_horizon_s : float
        The tilt (roll and pitch) turns on at the last rate for at most this long; yaw for as
        long as predicted. A multirotor's tilt swings back (it is how it accelerates, and a
        shaking camera's is jitter), where a heading turns on: extrapolated at the rate
        between two frames, the jitter of the unseen meadow flight (1.5° RMS up to 15 Hz)
        turned a frame predicted 0.3–0.5 s ahead (after a slow detection, in a node) by tens
        of degrees. Frames a camera's period apart are predicted as before. SIFT's graph at 1×
        there: 512 and 542 frames posed (two runs) against 431 and 450, no more global
        searches after a lost track (0 against 8–10 a run); in order over every frame nothing
        changes.
    floor_rel_height : float
        Smallest horizontal and vertical σ, as a share of height (fixes' covariances are
        calibrated, but a window needs room).
    floor_yaw_deg, floor_tilt_deg : float
        Smallest σ of yaw and tilt.
    max_gap_s : float
        Fixes further apart than this give no velocity.
    horizon_s : float
        No prediction further than this after the last fix. Longer than ``max_gap_s``: a
        frame that comes long after a slow fix (a global search takes about a second) is
        still predicted, its uncertainty grown by the model, instead of searched globally
        again, and again.
    widen_fixes, narrow_fixes : int
        Over how many fixes the prediction's inflation (`Inflation`) follows a larger error,
        and a smaller one: its averaging weights are their inverses. Quick to widen, slow to
        narrow.
    max_inflation : float
        Largest factor the inflation widens a σ by (1: never widened).

    """

    accel_sigma_m_s2: float = 3.0
    yaw_accel_sigma_deg_s2: float = 180.0
    tilt_accel_sigma_deg_s2: float = 180.0
    tilt_rate_sigma_deg_s: float = 60.0
    floor_rel_height: float = 0.01
    floor_yaw_deg: float = 1.0
    floor_tilt_deg: float = 2.0
    max_gap_s: float = 0.5
    horizon_s: float = 3.0
    tilt_turn_horizon_s: float = 0.1
    widen_fixes: int = 5
    narrow_fixes: int = 60
    max_inflation: float = 3.0

    def __post_init__(self) -> None:
        """Refuse settings outside their ranges."""
        if min(self.widen_fixes, self.narrow_fixes) < 1 or self.max_inflation < 1:
            raise ValueError('widen_fixes and narrow_fixes must be ≥ 1, max_inflation ≥ 1')
        if not self.tilt_turn_horizon_s >= 0:
            raise ValueError('tilt_turn_horizon_s must be ≥ 0')


@dataclass(frozen=True)
class _Fix:
    stamp: float
    T_world_cam: RigidTransform
    sigma_xy_m: float
    sigma_z_m: float
    sigma_yaw_deg: float
    sigma_tilt_deg: float


class Inflation:
    """How much wider than the motion model the track's predictions turn out to be.

    Covariance matching (Mehra, "On the identification of variances and adaptive Kalman
    filtering", IEEE Trans. Automatic Control 15(2), 1970): each fix that lands where a
    prediction was made gives its squared error in horizontal position, height, yaw and the
    optical axis's direction, each over the variance the prediction and the fix stated
    together (summed over both axes for position and tilt). Their running mean is 1 for a
    model that is right; a σ is widened by the square root of its mean when that is above 1,
    up to `MotionModel.max_inflation`, and never narrowed below the model's.

    The mean follows a larger error quickly (over `MotionModel.widen_fixes`) and a smaller
    one slowly (`MotionModel.narrow_fixes`), as an envelope follower does: a σ too small
    loses the frame (its right matches fall outside the window, or the gate refuses its fix),
    one too large only costs time; and the errors of a shaking camera come in bursts. So it
    is an upper envelope, not a variance: for Gaussian errors as large as the model says it
    would settle where one ratio in ten is above it, and widen σ by 1.5 (position, tilt) to
    1.7 (height, yaw); the model's floors keep the ratios of a smooth flight far below 1
    (survey_30hz: never widened), and the errors of a shaking one are heavier-tailed than
    Gaussian.

    On the unseen meadow flight (1.5° RMS of tilt jitter up to 15 Hz; ORB, detecting every
    frame), the model's predictions were 1.4 σ off in horizontal position in median and 6 σ
    at the 99th percentile, and 95 of the frames that frame mode localized correctly failed
    (53 too few matches in the window, 32 gated). A symmetric mean over 30 fixes widened σ by
    1.2 in median and left 27; this one widens by about 2 and leaves 2. A wrong fix that got
    through widens the σ too, at most `MotionModel.max_inflation` times.
    """

    def __init__(self, model: MotionModel) -> None:
        self.model = model
        self._mean = np.ones(4)

    @property
    def factors(self) -> FloatArray:
        """Factors of σ for horizontal position, height, yaw and tilt (each ≥ 1)."""
        return np.clip(np.sqrt(self._mean), 1.0, self.model.max_inflation)

    def learn(self, prior: Prior, T_world_cam: RigidTransform, covariance: FloatArray) -> None:
        """Add a fix made where ``prior`` (not inflated) predicted it; its 6×6 covariance."""
        C = np.asarray(covariance, np.float64)
        d, total = _against_prior(prior, T_world_cam, C)
        axis = float(np.clip(T_world_cam.R[:, 2] @ prior.T_world_cam.R[:, 2], -1.0, 1.0))
        squared = np.array([d[0] ** 2 + d[1] ** 2, d[2] ** 2, d[3] ** 2, math.acos(axis) ** 2])
        stated = np.array([total[0, 0] + total[1, 1], total[2, 2], total[3, 3],
                           2 * math.radians(prior.sigma_tilt_deg) ** 2 + C[3, 3] + C[4, 4]])
        ratios = squared / stated
        weights = np.where(ratios > self._mean, 1.0 / self.model.widen_fixes,
                           1.0 / self.model.narrow_fixes)
        self._mean = (1.0 - weights) * self._mean + weights * ratios

    def widened(self, prior: Prior) -> Prior:
        """Return ``prior`` with its σ widened by `factors`."""
        xy, z, yaw, tilt = self.factors
        if xy == z == yaw == tilt == 1.0:
            return prior
        return replace(prior, sigma_xy_m=prior.sigma_xy_m * xy, sigma_z_m=prior.sigma_z_m * z,
                       sigma_yaw_deg=prior.sigma_yaw_deg * yaw,
                       sigma_tilt_deg=prior.sigma_tilt_deg * tilt,
                       widening=(float(xy), float(z), float(yaw), float(tilt)))


class TrackPredictor:
    """Constant-velocity prediction from the last two fixes: position, and attitude.

    The attitude turns on at the rate between the two fixes, about all three axes (ω =
    log(R₂ R₁ᵀ)/Δt, as `fix_velocity`), not only about the vertical: holding the tilt, a
    frame of survey_30hz (roll and pitch within 10°) was predicted 1.6 px off in median and
    5 px at the 90th percentile of frames; turning it on, 0.1 and 1.3 px. Its σ are widened
    by what the fixes show of the model's error (`Inflation`), which outlives a track: it is
    the vehicle's shaking, not the track's.
    """

    def __init__(self, model: MotionModel | None = None) -> None:
        self.model = model or MotionModel()
        self.inflation = Inflation(self.model)
        self._fixes: list[_Fix] = []

    def reset(self) -> None:
        """Forget the track (not its `inflation`)."""
        self._fixes.clear()

    @property
    def last_stamp(self) -> float | None:
        """Stamp of the last fix, or None."""
        return self._fixes[-1].stamp if self._fixes else None

    @property
    def last_pose(self) -> RigidTransform | None:
        """Pose of the last fix, or None."""
        return self._fixes[-1].T_world_cam if self._fixes else None

    @property
    def knows_velocity(self) -> bool:
        """Whether the last two fixes are close enough in time to give a velocity."""
        return (len(self._fixes) == 2
                and self._fixes[1].stamp - self._fixes[0].stamp <= self.model.max_gap_s)

    def update(self, stamp: float, T_world_cam: RigidTransform, covariance: FloatArray) -> None:
        """Add a fix (its 6×6 covariance, `pose_refinement`)."""
        C = np.asarray(covariance, np.float64)
        fix = _Fix(stamp, T_world_cam, float(np.sqrt(max(C[0, 0], C[1, 1]))),
                   float(np.sqrt(C[2, 2])), math.degrees(float(np.sqrt(C[5, 5]))),
                   math.degrees(float(np.sqrt(max(C[3, 3], C[4, 4])))))
        if self._fixes and stamp <= self._fixes[-1].stamp:
            self._fixes.clear()  # time went back: a new track
        predicted = self._predicted(stamp) if self.knows_velocity else None
        if predicted is not None:
            self.inflation.learn(predicted, T_world_cam, C)
        self._fixes = (self._fixes + [fix])[-2:]

    def predict(self, stamp: float) -> Prior | None:
        """Predict the prior at ``stamp``; None without a fix or when the last is too old."""
        predicted = self._predicted(stamp)
        return None if predicted is None else self.inflation.widened(predicted)

    def _predicted(self, stamp: float) -> Prior | None:
        """Return the motion model's prediction (not inflated), or None."""
        if not self._fixes:
            return None
        model = self.model
        last = self._fixes[-1]
        dt = stamp - last.stamp
        if dt < 0 or dt > model.horizon_s:
            return None
        velocity, turn_rate = np.zeros(3), np.zeros(3)
        sigma_v, sigma_yaw_rate, sigma_tilt_rate = 0.0, 0.0, 0.0
        if self.knows_velocity:
            first = self._fixes[0]
            span = last.stamp - first.stamp
            velocity = (last.T_world_cam.t - first.T_world_cam.t) / span
            turn_rate = angular_velocity_world(first.T_world_cam.R, last.T_world_cam.R, span)
            sigma_v = math.hypot(last.sigma_xy_m, first.sigma_xy_m) / span
            sigma_yaw_rate = math.hypot(last.sigma_yaw_deg, first.sigma_yaw_deg) / span
            sigma_tilt_rate = math.hypot(last.sigma_tilt_deg, first.sigma_tilt_deg) / span
        else:  # one fix: no velocity known, allow for a brisk one
            sigma_v = 0.5 * float(last.T_world_cam.t[2])
            sigma_yaw_rate = 45.0
        position = last.T_world_cam.t + velocity * dt
        turn = turn_rate * dt
        turn[:2] = turn_rate[:2] * min(dt, model.tilt_turn_horizon_s)
        turned, _ = cv2.Rodrigues(turn)
        rotation = np.asarray(turned, np.float64) @ last.T_world_cam.R
        height = max(float(position[2]), 1e-3)
        floor = model.floor_rel_height * height
        drift = 0.5 * model.accel_sigma_m_s2 * dt ** 2
        sigma_xy = max(floor, math.sqrt(last.sigma_xy_m ** 2 + (sigma_v * dt) ** 2
                                        + drift ** 2))
        sigma_z = max(floor, math.sqrt(last.sigma_z_m ** 2 + (sigma_v * dt) ** 2
                                       + drift ** 2))
        sigma_yaw = max(model.floor_yaw_deg, math.sqrt(
            last.sigma_yaw_deg ** 2 + (sigma_yaw_rate * dt) ** 2
            + (0.5 * model.yaw_accel_sigma_deg_s2 * dt ** 2) ** 2))
        if self.knows_velocity:  # turning on at the last rate, as yaw does
            sigma_tilt = max(model.floor_tilt_deg, math.sqrt(
                last.sigma_tilt_deg ** 2 + (sigma_tilt_rate * dt) ** 2
                + (0.5 * model.tilt_accel_sigma_deg_s2 * dt ** 2) ** 2))
        else:
            sigma_tilt = model.floor_tilt_deg + model.tilt_rate_sigma_deg_s * dt
        try:
            return Prior(RigidTransform.from_rotation_translation(rotation, position),
                         sigma_xy, sigma_z, sigma_yaw, sigma_tilt, 'track')
        except PriorError:
            return None
