"""Calibration of the pose covariance against ground truth: a variance factor per algorithm.

`pose_refinement.pose_covariance` scales (JᵀJ)⁻¹ by the residuals it sees, which assumes that
the points' errors are independent and as large as the residuals say. They are not quite: a
detector's keypoints share errors that no number of matches averages away (its localisation
in scale space, the resampling of frame and map), and matching a frame against a map of
another ground sampling distance pairs keypoints of different octaves, whose errors the
frame's residuals understate. So the raw covariance is off by a factor of its own, which grows
with the scale change. It is measured, not guessed:

    calibrated covariance = f₀ · max(1, s)^p · raw covariance

with s the scale change at the pose (`scale_change`: frame GSD over map GSD; above 1 the frame
is the coarser). On flights with ground truth, every localized frame's position NEES e·Σ⁻¹·e
with the raw covariance gives the fit: f₀ puts 95 % of the frames with s ≤ `NEAR_SCALE`
inside their 95 % ellipsoid (the 95th percentile of their NEES over χ²₃(0.95) = 7.815), and p
(≥ 0) does the same for the frames of larger s. A factor below 1 is kept: where the residuals
overstate the errors (AKAZE's), a covariance too large is as wrong as one too small, and makes
the integrity checks reject good fixes.

A calibration file (``config/covariance_calibration.yaml``, written by ``feature-localizer
calibrate``)::

    tuned_on: [hover_rotate, z_sweep]     # the datasets it was fitted on
    algorithms:
      SIFT: {variance_factor: 2.25, scale_exponent: 0.0, frames: 361, far_frames: 120}
    flight_tuned_on: [hover_rotate, z_sweep, envelope]
    flight_algorithms:
      SIFT: {variance_factor: 1.5, scale_exponent: 3.1, frames: 603, far_frames: 458}

An algorithm without an entry gets the largest factor and exponent of the file (the most
cautious known).

Flight mode (`flight`) matches a view resampled to the map's GSD, heading and nadir, so its raw
covariance is off by other factors than frame mode's: it has fits of its own, under
``flight_algorithms`` (the same form, fitted with ``calibrate --mode flight`` on flights run in
flight mode). A file without them gives flight mode frame mode's fits.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
import math
import os

import numpy as np

from feature_localizer.core.yaml_config import load_yaml_mapping, require
from feature_localizer.errors import ConfigError
from feature_localizer.package_files import package_file

#: χ² of 3 degrees of freedom at 95 %: the 95 % position ellipsoid.
CHI2_3DOF_95 = 7.815
#: Share of the tuning frames the fit puts inside their 95 % ellipsoid.
TUNING_SHARE = 0.95
#: Frames up to this scale change fit the factor; those beyond it, the exponent.
NEAR_SCALE = 1.25
#: Largest exponent the fit tries.
MAX_EXPONENT = 4.0
#: The packaged calibration, relative to the package's share folder.
PACKAGED = 'config/covariance_calibration.yaml'


@dataclass(frozen=True)
class AlgorithmCalibration:
    """One algorithm's fit: f₀, p, and the frames each was fitted on."""

    variance_factor: float = 1.0
    scale_exponent: float = 0.0
    frames: int = 0
    far_frames: int = 0

    def factor(self, scale: float) -> float:
        """Return f₀ · max(1, scale)^p."""
        return float(self.variance_factor * max(1.0, scale) ** self.scale_exponent)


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
                                    max(f.scale_exponent for f in fits.values()))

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
                   'frames': fit.frames, 'far_frames': fit.far_frames}
            for name, fit in fits.items()}


def _share_factor(values: Sequence[float] | np.ndarray) -> float:
    """Return the factor that puts `TUNING_SHARE` of NEES ``values`` inside the ellipsoid."""
    return float(np.quantile(values, TUNING_SHARE)) / CHI2_3DOF_95


def fit_calibration(raw_nees: Sequence[float], scales: Sequence[float]) -> AlgorithmCalibration:
    """Fit f₀ and p to frames' raw-covariance NEES and scale changes (module docstring).

    Raises
    ------
    ValueError
        Without frames at a scale change up to `NEAR_SCALE` to fit f₀ on.

    """
    nees = np.asarray(raw_nees, np.float64)
    scale = np.asarray(scales, np.float64)
    usable = np.isfinite(nees) & np.isfinite(scale)
    nees, scale = nees[usable], scale[usable]
    near = scale <= NEAR_SCALE
    if not near.any():
        raise ValueError(f'no localized frame with ground truth and a covariance at a scale '
                         f'change up to {NEAR_SCALE:g} to fit on')
    factor = _share_factor(nees[near])
    far_nees, far_scale = nees[~near], scale[~near]
    exponent = 0.0
    if len(far_nees) and _share_factor(far_nees / factor) > 1.0:
        low, high = 0.0, MAX_EXPONENT
        for _ in range(50):  # the share factor falls as p grows: bisect for 1
            exponent = (low + high) / 2
            if _share_factor(far_nees / (factor * far_scale ** exponent)) > 1.0:
                low = exponent
            else:
                high = exponent
        exponent = high
    return AlgorithmCalibration(factor, exponent, int(near.sum()), int((~near).sum()))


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
        fits[str(name)] = AlgorithmCalibration(factor, exponent, int(fit.get('frames', 0)),
                                               int(fit.get('far_frames', 0)))
    return fits


def _number(value: object, path: str | os.PathLike[str], key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(path, key, f'expected a number, got {value!r}')
    return float(value)


@lru_cache(maxsize=1)
def packaged_covariance_calibration() -> CovarianceCalibration:
    """Return the calibration shipped with the package (`PACKAGED`), read once."""
    return load_covariance_calibration(package_file(PACKAGED))
