"""Fit the covariance's variance factors on a flight with ground truth (``calibrate``).

Each algorithm runs over the dataset with the raw covariance (`CovarianceCalibration()`) and
the integrity checks on, so the factors describe the poses that are reported; the position
NEES of its localized frames gives its factor (`fit_variance_factor`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import os
from pathlib import Path

import yaml

from feature_localizer.core.covariance_calibration import (
    CovarianceCalibration,
    fit_variance_factor,
)
from feature_localizer.evaluation.dataset_evaluation import DatasetEvaluation, evaluate_dataset
from feature_localizer.evaluation.run import Progress


def tune_covariance(folder: str | os.PathLike[str], algorithms: Sequence[str], every: int = 1,
                    progress: Callable[[str], Progress | None] | None = None
                    ) -> tuple[CovarianceCalibration, DatasetEvaluation]:
    """Return the calibration fitted on ``folder`` and the raw-covariance evaluation it used.

    Raises
    ------
    ValueError
        If an algorithm localized no frame with ground truth (nothing to fit on).

    """
    evaluation = evaluate_dataset(folder, algorithms, every, progress,
                                  calibration=CovarianceCalibration())
    factors, frames = {}, {}
    for report in evaluation.reports:
        nees = [f.position_nees for f in report.frames if f.position_nees is not None]
        try:
            factors[report.algorithm] = fit_variance_factor(nees)
        except ValueError as err:
            raise ValueError(f'{report.algorithm}: {err}') from err
        frames[report.algorithm] = len(nees)
    return CovarianceCalibration(factors, evaluation.name, frames), evaluation


def write_calibration(path: Path, calibration: CovarianceCalibration, command: str) -> None:
    """Write a calibration file, saying in its first lines how it was made."""
    header = (f'# Variance factors of the pose covariance (feature_localizer.core.'
              f'covariance_calibration),\n# fitted by: {command}\n')
    path.write_text(header + yaml.safe_dump(calibration.document(), sort_keys=False),
                    encoding='utf-8')
