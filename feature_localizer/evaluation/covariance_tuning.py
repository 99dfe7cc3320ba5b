"""Fit the covariance calibration on flights with ground truth (``calibrate``).

Each algorithm runs over the datasets (in frame mode or flight mode) with the raw covariance
(`CovarianceCalibration()`) and the integrity checks on but the one that reads the covariance
(``uncertainty``: its alert limit infinite), so the fit describes the poses that can be
reported without depending on itself; the position errors, raw covariances, lines of sight and
scale changes of its localized frames, pooled over the datasets, give its factor, exponent and
scale floor (`fit_calibration`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math
import os
from pathlib import Path

import numpy as np
import yaml

from feature_localizer.core.covariance_calibration import (
    AlgorithmCalibration,
    CovarianceCalibration,
    fit_calibration,
    sight_vector,
)
from feature_localizer.core.integrity import IntegrityConfig
from feature_localizer.evaluation.dataset_evaluation import DatasetEvaluation, evaluate_dataset
from feature_localizer.evaluation.run import Progress


def tune_covariance(folders: Sequence[str | os.PathLike[str]], algorithms: Sequence[str],
                    every: int = 1,
                    progress: Callable[[str], Progress | None] | None = None,
                    mode: str = 'frame'
                    ) -> tuple[dict[str, AlgorithmCalibration], list[DatasetEvaluation]]:
    """Return the fits per algorithm in ``mode`` on ``folders``, and the raw evaluations.

    In flight mode the flights run as `evaluate --mode flight` runs them (own fixes and the
    bags' sensors as priors, never the ground truth).

    Raises
    ------
    ValueError
        If an algorithm localized no frame to fit on (`fit_calibration`).

    """
    checks = IntegrityConfig(alert_limit=math.inf)
    # detections only: a tracked frame's covariance is built on its anchor's
    evaluations = [evaluate_dataset(folder, algorithms, every, progress, checks,
                                    CovarianceCalibration(), mode, tracking=None)
                   for folder in folders]
    fits: dict[str, AlgorithmCalibration] = {}
    for index, name in enumerate(algorithms):
        fitted = [(f, sight_vector(f.T_world_est))
                  for evaluation in evaluations for f in evaluation.reports[index].frames
                  if f.position_nees is not None and f.T_world_est is not None]
        try:
            fits[evaluations[0].reports[index].algorithm] = fit_calibration(
                np.array([f.position_error_xyz_m for f, _ in fitted]).reshape(-1, 3),
                np.array([f.covariance for f, _ in fitted]).reshape(-1, 6, 6)[:, :3, :3],
                np.array([sight for _, sight in fitted]).reshape(-1, 3),
                np.array([1.0 / f.scale for f, _ in fitted]))
        except ValueError as err:
            raise ValueError(f'{name}: {err}') from err
    return fits, evaluations


def write_calibration(path: Path, calibration: CovarianceCalibration, command: str) -> None:
    """Write a calibration file, saying in its first lines how it was made."""
    header = (f'# Calibration of the pose covariance (feature_localizer.core.'
              f'covariance_calibration),\n# fitted by: {command}\n')
    path.write_text(header + yaml.safe_dump(calibration.document(), sort_keys=False),
                    encoding='utf-8')
