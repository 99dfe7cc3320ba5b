"""One dataset evaluated with several algorithms, and what that writes: `evaluate` and `main`.

`evaluate_dataset` reads the dataset once and runs each algorithm over its frames;
`write_outputs` writes the files asked for (JSON, CSV, TUM trajectories, plots). The command
``feature-localizer evaluate`` and the main job (`main_job`) both go through these two.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import os
from pathlib import Path

import numpy as np

from feature_localizer.core.covariance_calibration import CovarianceCalibration
from feature_localizer.core.flight import FLIGHT_COUNTERS
from feature_localizer.core.integrity import IntegrityConfig
from feature_localizer.core.prior import Prior
from feature_localizer.core.tracking import DEFAULT_TRACKING, TrackingConfig
from feature_localizer.evaluation.report import (
    markdown_table,
    write_csv,
    write_reports_json,
    write_trajectories,
)
from feature_localizer.evaluation.run import (
    AlgorithmReport,
    evaluate,
    evaluation_warnings,
    EvaluationInputs,
    Progress,
)
from feature_localizer.io.dataset import load_dataset

#: The least widening of a prior's σ (`prior.Prior.widening`) the flight line reports.
SHOWN_WIDENING = 1.05


@dataclass(frozen=True)
class DatasetEvaluation:
    """The reports of every algorithm on one dataset, and the inputs they share."""

    inputs: EvaluationInputs
    reports: tuple[AlgorithmReport, ...]

    @property
    def name(self) -> str:
        """The dataset folder's name."""
        return self.inputs.dataset.root.name

    def table(self) -> str:
        """Return the results table (Markdown)."""
        return markdown_table(self.reports)

    def flight_lines(self) -> list[str]:
        """Return, in flight mode, a line per algorithm: priors, first fix, modes, counts, refused.

        The first fix is the bag's frame index of the first localized frame.
        """
        lines = []
        for report in self.reports:
            if report.mode != 'flight':
                continue
            counts = report.flight_counts
            modes = ', '.join(f'{name} {n}' for name, n in counts.get('modes', {}).items())
            refused = counts.get('refused', {})
            first = next((f.index for f in report.frames if f.localized), None)
            lines.append(f"{report.algorithm}: priors from {', '.join(report.prior_inputs)}; "
                         + ('no fix' if first is None else f'first fix at frame {first}')
                         + f'; frames by mode: {modes}'
                         + ''.join(f'; {counter.label} {counts[counter.key]}'
                                   for counter in FLIGHT_COUNTERS if counts.get(counter.key))
                         + (f"; refused: {', '.join(f'{k} ×{v}' for k, v in refused.items())}"
                            if refused else '')
                         + _widening(report))
        return lines

    def warnings(self) -> list[str]:
        """Return what the reader must know beside the table (`evaluation_warnings`)."""
        return evaluation_warnings(self.inputs, self.reports[0]) if self.reports else []


@dataclass(frozen=True)
class OutputPaths:
    """Where an evaluation writes its files; None: not written."""

    json: Path | None = None
    csv: Path | None = None
    tum: Path | None = None
    plots: Path | None = None


def evaluate_dataset(folder: str | os.PathLike[str], algorithms: Sequence[str], every: int = 1,
                     progress: Callable[[str], Progress | None] | None = None,
                     integrity: IntegrityConfig | None = None,
                     calibration: CovarianceCalibration | None = None, mode: str = 'frame',
                     sensors: bool = True,
                     initial_pose: Prior | None = None,
                     tracking: TrackingConfig | None = DEFAULT_TRACKING) -> DatasetEvaluation:
    """Evaluate each of ``algorithms`` on every ``every``-th frame of the dataset ``folder``.

    ``progress(algorithm)`` gives the progress callback of one algorithm's run; ``integrity``
    and ``calibration`` configure the checks and the covariance, ``mode``, ``sensors``,
    ``initial_pose`` and ``tracking`` flight mode (`evaluate`).

    Raises
    ------
    ConfigError
        For a missing or broken part of the dataset, naming the file and key.
    ValueError
        For an unknown algorithm.

    """
    inputs = EvaluationInputs.of(load_dataset(folder))
    reports = tuple(evaluate(inputs, name, every, progress(name) if progress else None,
                             integrity, calibration, mode, sensors, initial_pose,
                             tracking=tracking)
                    for name in algorithms)
    return DatasetEvaluation(inputs, reports)


def write_outputs(evaluation: DatasetEvaluation, paths: OutputPaths) -> list[Path]:
    """Write the files of ``paths``; return the figures written (none without ``plots``)."""
    if paths.json:
        write_reports_json(paths.json, evaluation.reports)
    if paths.csv:
        write_csv(paths.csv, evaluation.reports)
    if paths.tum:
        write_trajectories(paths.tum, evaluation.reports)
    if not paths.plots:
        return []
    from feature_localizer.evaluation.plots import write_plots

    return write_plots(paths.plots, evaluation.reports, evaluation.inputs.map_view,
                       evaluation.name)


def _widening(report: AlgorithmReport) -> str:
    """``; prior σ widened …``: the median and largest `FrameRecord.prior_widening`.

    Or '' when no σ was widened by `SHOWN_WIDENING` or more (the line gives one decimal).
    """
    widened = np.array([f.prior_widening for f in report.frames if f.prior_widening is not None])
    if not widened.size or widened.max() < SHOWN_WIDENING:
        return ''
    median, most = ('/'.join(f'{v:.1f}' for v in row)
                    for row in (np.median(widened, axis=0), widened.max(axis=0)))
    return (f'; prior σ widened ×{median} in median, ×{most} at most '
            '(horizontal position/height/yaw/tilt)')
