"""Calibration of the pose covariance against ground truth: one variance factor per algorithm.

`pose_refinement.pose_covariance` scales (JᵀJ)⁻¹ by the residuals it sees, which assumes that
the points' errors are independent. They are not quite: a detector's keypoints share errors
that no number of matches averages away (its localisation in scale space, the resampling of
frame and map), so the raw covariance is too small by a factor of its own. The factor is
measured, not guessed: on a tuning flight with ground truth, the position NEES
e·Σ⁻¹·e of every localized frame is computed with the raw covariance, and the factor is the
one that puts 95 % of the frames inside their 95 % ellipsoid (its 95th percentile over
χ²₃(0.95) = 7.815; never below 1). Calibrated covariance = factor × raw.

A calibration file (``config/covariance_calibration.yaml``, written by ``feature-localizer
calibrate``)::

    tuned_on: hover_rotate            # the dataset the factors were fitted on
    variance_factors:                 # algorithm -> factor (≥ 1)
      SIFT: 2.3
      ORB: 4.1
    frames: {SIFT: 361, ORB: 361}     # frames each factor was fitted on

An algorithm without a factor gets the largest factor of the file (the most cautious known).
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
#: Share of the tuning frames the fitted factor puts inside their 95 % ellipsoid.
TUNING_SHARE = 0.95
#: The packaged calibration, relative to the package's share folder.
PACKAGED = 'config/covariance_calibration.yaml'


@dataclass(frozen=True)
class CovarianceCalibration:
    """Variance factors per algorithm (module docstring); empty: the raw covariance."""

    variance_factors: Mapping[str, float] = field(default_factory=dict)
    tuned_on: str = ''
    frames: Mapping[str, int] = field(default_factory=dict)

    def factor(self, algorithm: str) -> float:
        """Return the factor of ``algorithm``: its own, else the largest of the file, else 1."""
        if algorithm in self.variance_factors:
            return float(self.variance_factors[algorithm])
        return max(self.variance_factors.values(), default=1.0)

    def document(self) -> dict[str, object]:
        """Return the yaml document of this calibration."""
        return {'tuned_on': self.tuned_on,
                'variance_factors': {k: round(float(v), 3)
                                     for k, v in self.variance_factors.items()},
                'frames': dict(self.frames)}


def fit_variance_factor(raw_nees: Sequence[float]) -> float:
    """Return the factor putting `TUNING_SHARE` of frames inside their 95 % ellipsoid (≥ 1).

    Raises
    ------
    ValueError
        Without any finite NEES to fit on.

    """
    values = np.asarray([v for v in raw_nees if math.isfinite(v)], np.float64)
    if len(values) == 0:
        raise ValueError('no localized frame with ground truth and a covariance to fit on')
    return max(1.0, float(np.quantile(values, TUNING_SHARE)) / CHI2_3DOF_95)


def load_covariance_calibration(path: str | os.PathLike[str]) -> CovarianceCalibration:
    """Read a calibration file.

    Raises
    ------
    ConfigError
        Naming the file and the key that is missing or wrong (a factor below 1, not a number).

    """
    doc = load_yaml_mapping(path)
    factors = require(doc, 'variance_factors', path)
    if not isinstance(factors, dict):
        raise ConfigError(path, 'variance_factors', 'expected a mapping algorithm -> factor')
    checked = {}
    for name, value in factors.items():
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or not math.isfinite(value) or value < 1.0):
            raise ConfigError(path, f'variance_factors.{name}',
                              f'expected a number ≥ 1, got {value!r}')
        checked[str(name)] = float(value)
    frames = doc.get('frames') or {}
    if not isinstance(frames, dict):
        raise ConfigError(path, 'frames', 'expected a mapping algorithm -> frames')
    return CovarianceCalibration(checked, str(doc.get('tuned_on', '')),
                                 {str(k): int(v) for k, v in frames.items()})


@lru_cache(maxsize=1)
def packaged_covariance_calibration() -> CovarianceCalibration:
    """Return the calibration shipped with the package (`PACKAGED`), read once."""
    return load_covariance_calibration(package_file(PACKAGED))
