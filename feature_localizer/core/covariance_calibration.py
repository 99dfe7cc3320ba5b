"""Calibration of the pose covariance against ground truth: per algorithm, a factor and a floor.

`pose_refinement.pose_covariance` scales (JᵀJ)⁻¹ by the residuals it sees, which assumes that
the points' errors are independent and as large as the residuals say. They are not quite: a
detector's keypoints share errors that no number of matches averages away (its localisation
in scale space, the resampling of frame and map), and matching a frame against a map of
another ground sampling distance pairs keypoints of different octaves, whose errors the
frame's residuals understate. So the raw covariance is off by a factor of its own, which grows
with the scale change, and by a floor: the octaves' positions disagree by a small *relative
scale*, the same for every point of a frame, which moves the camera along its line of sight to
the ground (a nadir camera: up or down) however many points there are. Both are measured, not
guessed:

    calibrated covariance = f₀ · max(1, s)^p · raw covariance + (κ · v)(κ · v)ᵀ

with s the scale change at the pose (`scale_change`: frame GSD over map GSD; above 1 the frame
is the coarser), v the camera's line of sight (`sight_vector`: from the ground point on its
optical axis to the camera, m) and κ the relative scale floor (position block only; a scale
error leaves the orientation alone). On flights with ground truth, every localized frame's
position error e and raw covariance give the fit: the errors across the line of sight (where
the floor adds nothing; 2 degrees of freedom) give f₀ — 95 % of the frames with s ≤
`NEAR_SCALE` inside their 95 % ellipse, the 95th percentile of their NEES over χ²₂(0.95) =
5.991 — and p (≥ 0) the same for the frames of larger s; then κ (≥ 0, the smallest that does)
puts 95 % of all the frames inside their 95 % ellipsoid in all three axes (NEES e·Σ⁻¹·e over
χ²₃(0.95) = 7.815). A factor below 1 is kept: where the residuals overstate the errors
(AKAZE's), a covariance too large is as wrong as one too small, and makes the integrity checks
reject good fixes.

Why the floor: without it, one factor has to cover the height errors of a few tenths of a
percent that the octaves' scale bias gives (measured in flight mode: up to 0.2 % of height on
the envelope, against a raw σ of 0.03 %); the factor then inflates the horizontal position and
the tilt as much, and a fix from a sliver of map at the top of a descent has a protection level
beyond the alert limit though it is right to 1 %.

A calibration file (``config/covariance_calibration.yaml``, written by ``feature-localizer
calibrate``)::

    tuned_on: [hover_rotate, z_sweep]     # the datasets it was fitted on
    algorithms:
      SIFT: {variance_factor: 2.25, scale_exponent: 0.0, frames: 361, far_frames: 120}
    flight_tuned_on: [hover_rotate, z_sweep, envelope]
    flight_algorithms:
      SIFT: {variance_factor: 1.5, scale_exponent: 0.4, scale_floor: 0.0006, frames: 603,
             far_frames: 458}

``scale_floor`` (κ) may be left out (0: no floor). An algorithm without an entry gets the
largest factor, exponent and floor of the file (the most cautious known).

Flight mode (`flight`) matches a view resampled to the map's GSD, heading and nadir, so its raw
covariance is off by other factors than frame mode's: it has fits of its own, under
``flight_algorithms`` (the same form, fitted with ``calibrate --mode flight`` on flights run in
flight mode). A file without them gives flight mode frame mode's fits.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache
import math
import os

import numpy as np
from numpy.typing import ArrayLike

from feature_localizer.core.pose_refinement import PoseCovariance
from feature_localizer.core.rigid_transform import FloatArray, RigidTransform
from feature_localizer.core.yaml_config import load_yaml_mapping, require
from feature_localizer.errors import ConfigError
from feature_localizer.package_files import package_file

#: χ² of 3 degrees of freedom at 95 %: the 95 % position ellipsoid.
CHI2_3DOF_95 = 7.815
#: χ² of 2 degrees of freedom at 95 %: the 95 % ellipse across the line of sight.
CHI2_2DOF_95 = 5.991
#: Share of the tuning frames the fit puts inside their 95 % ellipsoid.
TUNING_SHARE = 0.95
#: Frames up to this scale change fit the factor; those beyond it, the exponent.
NEAR_SCALE = 1.25
#: Largest exponent the fit tries.
MAX_EXPONENT = 4.0
#: Largest relative scale floor the fit tries (and a file may hold).
MAX_SCALE_FLOOR = 0.1
#: A line of sight is taken at least this steep (its cosine to the vertical), so that a camera
#: looking at the horizon does not get an unbounded floor.
MIN_SIGHT_COSINE = 0.2
#: The packaged calibration, relative to the package's share folder.
PACKAGED = 'config/covariance_calibration.yaml'


@dataclass(frozen=True)
class AlgorithmCalibration:
    """One algorithm's fit: f₀, p, κ, and the frames they were fitted on."""

    variance_factor: float = 1.0
    scale_exponent: float = 0.0
    frames: int = 0
    far_frames: int = 0
    #: κ: the relative scale error no number of points averages away.
    scale_floor: float = 0.0

    def factor(self, scale: float) -> float:
        """Return f₀ · max(1, scale)^p."""
        return float(self.variance_factor * max(1.0, scale) ** self.scale_exponent)

    def calibrated(self, raw: PoseCovariance, T_world_cam: RigidTransform,
                   scale: float) -> PoseCovariance:
        """Return ``raw`` calibrated at the pose ``T_world_cam`` of scale change ``scale``."""
        scaled = raw.scaled(self.factor(scale))
        if not self.scale_floor:
            return scaled
        v = self.scale_floor * sight_vector(T_world_cam)
        covariance = scaled.covariance.copy()
        covariance[:3, :3] += np.outer(v, v)
        return PoseCovariance(covariance, raw.rms_px, raw.points)


def sight_vector(T_world_cam: RigidTransform) -> FloatArray:
    """Return the camera's position minus the ground point (world z = 0) on its optical axis.

    A relative error ε of the view's scale about that point moves the camera by ε times this
    vector. Its steepness is taken as at least `MIN_SIGHT_COSINE`.
    """
    axis = np.asarray(T_world_cam.R, np.float64)[:, 2]  # the optical axis, world
    height = float(T_world_cam.t[2])
    down = max(-float(axis[2]), MIN_SIGHT_COSINE)
    return np.asarray(-axis * (height / down), np.float64)


@dataclass(frozen=True)
class CovarianceCalibration:
    """The fits per algorithm (module docstring); empty: the raw covariance."""

    algorithms: Mapping[str, AlgorithmCalibration] = field(default_factory=dict)
    tuned_on: tuple[str, ...] = ()
    #: Flight mode's fits (empty: frame mode's serve), and the datasets they were fitted on.
    flight_algorithms: Mapping[str, AlgorithmCalibration] = field(default_factory=dict)
    flight_tuned_on: tuple[str, ...] = ()

    def of(self, algorithm: str, mode: str = 'frame') -> AlgorithmCalibration:
        """Return the fit of ``algorithm`` in ``mode`` (``frame`` or ``flight``).

        Its own, else the most cautious of the mode's, else none; flight mode without fits of
        its own takes frame mode's.
        """
        fits = (self.flight_algorithms if mode == 'flight' and self.flight_algorithms
                else self.algorithms)
        if algorithm in fits:
            return fits[algorithm]
        if not fits:
            return AlgorithmCalibration()
        return AlgorithmCalibration(max(f.variance_factor for f in fits.values()),
                                    max(f.scale_exponent for f in fits.values()),
                                    scale_floor=max(f.scale_floor for f in fits.values()))

    def document(self) -> dict[str, object]:
        """Return the yaml document of this calibration."""
        doc: dict[str, object] = {'tuned_on': list(self.tuned_on),
                                  'algorithms': _fits_document(self.algorithms)}
        if self.flight_algorithms:
            doc['flight_tuned_on'] = list(self.flight_tuned_on)
            doc['flight_algorithms'] = _fits_document(self.flight_algorithms)
        return doc


def _fits_document(fits: Mapping[str, AlgorithmCalibration]) -> dict[str, object]:
    return {name: {'variance_factor': round(fit.variance_factor, 3),
                   'scale_exponent': round(fit.scale_exponent, 3),
                   **({'scale_floor': float(f'{fit.scale_floor:.3g}')} if fit.scale_floor
                      else {}),
                   'frames': fit.frames, 'far_frames': fit.far_frames}
            for name, fit in fits.items()}


def _share_factor(values: Sequence[float] | np.ndarray, chi2: float = CHI2_3DOF_95) -> float:
    """Return the factor that puts `TUNING_SHARE` of NEES ``values`` inside ``chi2``."""
    return float(np.quantile(values, TUNING_SHARE)) / chi2


def fit_calibration(errors: ArrayLike, covariances: ArrayLike, sights: ArrayLike,
                    scales: ArrayLike) -> AlgorithmCalibration:
    """Fit f₀, p and κ to frames' position errors and raw covariances (module docstring).

    ``errors`` are estimate minus truth (N × 3, m), ``covariances`` the raw position blocks
    (N × 3 × 3), ``sights`` the `sight_vector` of each estimate, ``scales`` the scale changes.

    Raises
    ------
    ValueError
        Without frames at a scale change up to `NEAR_SCALE` to fit f₀ on.

    """
    e = np.asarray(errors, np.float64).reshape(-1, 3)
    covariance = np.asarray(covariances, np.float64).reshape(-1, 3, 3)
    sight = np.asarray(sights, np.float64).reshape(-1, 3)
    scale = np.asarray(scales, np.float64)
    usable = (np.isfinite(e).all(axis=1) & np.isfinite(covariance).all(axis=(1, 2))
              & np.isfinite(sight).all(axis=1) & (np.linalg.norm(sight, axis=1) > 0)
              & np.isfinite(scale))
    e, covariance, sight, scale = e[usable], covariance[usable], sight[usable], scale[usable]
    near = scale <= NEAR_SCALE
    if not near.any():
        raise ValueError(f'no localized frame with ground truth and a covariance at a scale '
                         f'change up to {NEAR_SCALE:g} to fit on')
    across = _nees_across(e, covariance, sight)
    factor = _share_factor(across[near], CHI2_2DOF_95)
    exponent = _fitted_exponent(across[~near] / factor, scale[~near])
    fit = AlgorithmCalibration(factor, exponent, int(near.sum()), int((~near).sum()))
    return replace(fit, scale_floor=_fitted_floor(e, covariance * np.array(
        [fit.factor(s) for s in scale])[:, None, None], sight))


def _nees_across(e: FloatArray, covariance: FloatArray, sight: FloatArray) -> FloatArray:
    """NEES of the errors' part across each line of sight (its marginal, 2 degrees of freedom)."""
    u = sight / np.linalg.norm(sight, axis=1)[:, None]
    helper = np.where(np.abs(u[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    b1 = np.cross(u, helper)
    b1 /= np.linalg.norm(b1, axis=1)[:, None]
    basis = np.stack([b1, np.cross(u, b1)], axis=2)  # N × 3 × 2, across the line of sight
    e2 = np.einsum('nij,ni->nj', basis, e)
    covariance2 = np.einsum('nik,nij,njl->nkl', basis, covariance, basis)
    return np.asarray(np.einsum('ni,ni->n', e2, np.linalg.solve(covariance2, e2[..., None])[
        ..., 0]), np.float64)


def _fitted_exponent(nees: FloatArray, scale: FloatArray) -> float:
    """Return the smallest p ≥ 0 that puts 95 % of ``nees`` / s^p inside the 95 % ellipse."""
    if not len(nees):
        return 0.0
    return _smallest_passing(lambda p: _share_factor(nees / scale ** p, CHI2_2DOF_95),
                             MAX_EXPONENT)


def _fitted_floor(e: FloatArray, covariance: FloatArray, sight: FloatArray) -> float:
    """Return the smallest κ ≥ 0 that puts 95 % of the 3-D NEES inside the 95 % ellipsoid."""
    def share(floor: float) -> float:
        total = covariance + floor ** 2 * np.einsum('ni,nj->nij', sight, sight)
        nees = np.einsum('ni,ni->n', e, np.linalg.solve(total, e[..., None])[..., 0])
        return _share_factor(nees)

    return _smallest_passing(share, MAX_SCALE_FLOOR)


def _smallest_passing(share: Callable[[float], float], largest: float) -> float:
    """Return the smallest x in [0, ``largest``] with ``share(x)`` ≤ 1 (0 if 0 passes).

    ``share`` falls as x grows, so bisection finds it (``largest`` if nothing smaller does).
    """
    if share(0.0) <= 1.0:
        return 0.0
    low, high = 0.0, largest
    for _ in range(50):
        middle = (low + high) / 2
        if share(middle) > 1.0:
            low = middle
        else:
            high = middle
    return high


def load_covariance_calibration(path: str | os.PathLike[str]) -> CovarianceCalibration:
    """Read a calibration file.

    Raises
    ------
    ConfigError
        Naming the file and the key that is missing or wrong (not a mapping, a factor that is
        not a positive number, a negative exponent).

    """
    doc = load_yaml_mapping(path)
    fits = _read_fits(require(doc, 'algorithms', path), path, 'algorithms')
    flight = (_read_fits(doc['flight_algorithms'], path, 'flight_algorithms')
              if 'flight_algorithms' in doc else {})
    tuned_on, flight_tuned_on = (_names(doc, key, path) for key in ('tuned_on',
                                                                      'flight_tuned_on'))
    return CovarianceCalibration(fits, tuned_on, flight, flight_tuned_on)


def _names(doc: dict[str, object], key: str, path: str | os.PathLike[str]) -> tuple[str, ...]:
    names = doc.get(key) or []
    if not isinstance(names, list):
        raise ConfigError(path, key, 'expected a list of dataset names')
    return tuple(str(name) for name in names)


def _read_fits(algorithms: object, path: str | os.PathLike[str], section: str
               ) -> dict[str, AlgorithmCalibration]:
    if not isinstance(algorithms, dict):
        raise ConfigError(path, section, 'expected a mapping algorithm -> fit')
    fits = {}
    for name, fit in algorithms.items():
        key = f'{section}.{name}'
        if not isinstance(fit, dict):
            raise ConfigError(path, key, 'expected a mapping with variance_factor')
        factor = _number(fit.get('variance_factor'), path, f'{key}.variance_factor')
        exponent = _number(fit.get('scale_exponent', 0.0), path, f'{key}.scale_exponent')
        if factor <= 0.0:
            raise ConfigError(path, f'{key}.variance_factor', f'must be > 0, got {factor:g}')
        if exponent < 0.0:
            raise ConfigError(path, f'{key}.scale_exponent', f'must be ≥ 0, got {exponent:g}')
        floor = _number(fit.get('scale_floor', 0.0), path, f'{key}.scale_floor')
        if not 0.0 <= floor <= MAX_SCALE_FLOOR:
            raise ConfigError(path, f'{key}.scale_floor',
                              f'must be in [0, {MAX_SCALE_FLOOR:g}], got {floor:g}')
        fits[str(name)] = AlgorithmCalibration(factor, exponent, int(fit.get('frames', 0)),
                                               int(fit.get('far_frames', 0)), floor)
    return fits


def _number(value: object, path: str | os.PathLike[str], key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(path, key, f'expected a number, got {value!r}')
    return float(value)


@lru_cache(maxsize=1)
def packaged_covariance_calibration() -> CovarianceCalibration:
    """Return the calibration shipped with the package (`PACKAGED`), read once."""
    return load_covariance_calibration(package_file(PACKAGED))
