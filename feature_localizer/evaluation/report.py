"""What an evaluation leaves: the results table, the JSON document, TUM trajectory files."""

from __future__ import annotations

from collections.abc import Sequence
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from feature_localizer.core.ground_truth import write_tum
from feature_localizer.core.localizer import STAGES
from feature_localizer.evaluation.criteria import is_correct
from feature_localizer.evaluation.run import AlgorithmReport
from feature_localizer.io.json_file import write_json

COLUMNS = ('algorithm', 'frames', 'localized %', 'correct %', 'false fixes', 'pos RMSE m',
           'pos RMSE % h', 'yaw RMSE °', 'tilt RMSE °', 'in 95 % ellipsoid', 'NEES',
           'median ms')


def table_rows(reports: Sequence[AlgorithmReport]) -> list[list[str]]:
    """One row of `COLUMNS` per report.

    *Correct*: within 2 % of the height and 2°; *false fixes*: localized but more than 5 % or
    5° off (`criteria`). The ellipsoid share and the mean position NEES (3 for a covariance
    that fits the errors) say how honest the covariances are.
    """
    rows = []
    for report in reports:
        s = report.summary()
        rows.append([s['algorithm'], str(s['frames']), f"{100 * s['success_rate']:.1f}",
                     f"{100 * s['correct_rate']:.1f}", str(s['false_fixes']),
                     _number(s['position_rmse_m'], 4),
                     _number(100 * s['position_rmse_rel_height'], 2),
                     _number(s['yaw_rmse_deg'], 2), _number(s['tilt_rmse_deg'], 2),
                     _number(100 * s['inside_95_ellipsoid'], 0) + ' %'
                     if not math.isnan(s['inside_95_ellipsoid']) else '—',
                     _number(s['mean_position_nees'], 1), _number(s['median_ms'], 1)])
    return rows


def markdown_table(reports: Sequence[AlgorithmReport],
                   first: tuple[str, str] | None = None) -> str:
    """Return the results as a Markdown table; ``first`` = (column, value) leads each row."""
    lead_header, lead = ([first[0]], [first[1]]) if first else ([], [])
    header = lead_header + list(COLUMNS)
    align = ['---'] * (len(lead) + 1) + ['---:'] * (len(COLUMNS) - 1)
    lines = ['| ' + ' | '.join(header) + ' |', '| ' + ' | '.join(align) + ' |']
    lines += ['| ' + ' | '.join(lead + row) + ' |' for row in table_rows(reports)]
    return '\n'.join(lines)


def stage_table(reports: Sequence[AlgorithmReport]) -> str:
    """Median milliseconds of every pipeline stage and frames/s per algorithm, as Markdown."""
    lines = ['| algorithm | frames | ' + ' | '.join(f'{s} ms' for s in STAGES) + ' | frames/s |',
             '| --- | ---: |' + ' ---: |' * (len(STAGES) + 1)]
    for report in reports:
        cells = []
        for stage in STAGES:
            values = [f.stage_ms[stage] for f in report.frames if stage in f.stage_ms]
            cells.append(f'{np.median(values):.1f}' if values else '—')
        total = float(np.median(report.timed_ms)) if report.timed_ms else math.nan
        lines.append(f'| {report.algorithm} | {len(report.frames)} | ' + ' | '.join(cells)
                     + f' | {1000 / total:.1f} |')
    return '\n'.join(lines)


def write_reports_json(path: str | os.PathLike[str],
                       reports: Sequence[AlgorithmReport]) -> None:
    """One report's document, or a list of them for several algorithms."""
    documents: Any = [r.document() for r in reports]
    write_json(path, documents[0] if len(documents) == 1 else documents)


def write_csv(path: str | os.PathLike[str], reports: Sequence[AlgorithmReport]) -> None:
    """Every frame of every algorithm, one row each."""
    import csv

    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = None
        for report in reports:
            for frame in report.frames:
                row = {'algorithm': report.algorithm, **frame.csv_row()}
                if writer is None:
                    writer = csv.DictWriter(stream, fieldnames=list(row))
                    writer.writeheader()
                writer.writerow(row)


def write_trajectories(folder: Path, reports: Sequence[AlgorithmReport]) -> list[Path]:
    """``ground_truth.tum`` and ``ALGORITHM.tum`` (localized frames) for ``evo_ape tum``."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    if reports:
        truth = [(f.stamp, f.T_world_true) for f in reports[0].frames
                 if f.T_world_true is not None]
        path = folder / 'ground_truth.tum'
        write_tum(path, [t for t, _ in truth], [T for _, T in truth])
        written.append(path)
    for report in reports:
        estimated = [(f.stamp, f.T_world_est) for f in report.frames
                     if f.T_world_est is not None]
        path = folder / f"{report.algorithm.replace('+', '_')}.tum"
        write_tum(path, [t for t, _ in estimated], [T for _, T in estimated])
        written.append(path)
    return written


def _number(value: float, digits: int) -> str:
    return '—' if value is None or math.isnan(value) else f'{value:.{digits}f}'


#: Scale-change bins (frame GSD over map GSD) of `scale_bin_table`.
SCALE_BINS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.5)


def scale_bin_table(reports: Sequence[AlgorithmReport]) -> str:
    """Correct % per scale-change bin (frame GSD / map GSD) and algorithm, as Markdown.

    Correct: localized with the position within `criteria.CORRECT_POSITION_REL` of the height
    (a pose can be "localized" from a wrong homography that passed the quality gates).
    """
    bins = list(zip(SCALE_BINS[:-1], SCALE_BINS[1:], strict=True))
    header = ['algorithm'] + [f'{a:g}–{b:g}×' for a, b in bins]
    lines = ['| ' + ' | '.join(header) + ' |',
             '| --- |' + ' ---: |' * len(bins)]
    for report in reports:
        cells = [report.algorithm]
        for low, high in bins:
            inside = [f for f in report.frames if f.scale > 0 and low <= 1 / f.scale < high]
            correct = sum(is_correct(f.position_error_rel_height) for f in inside)
            cells.append(f'{100 * correct / len(inside):.0f} ({len(inside)})' if inside
                         else '—')
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)
