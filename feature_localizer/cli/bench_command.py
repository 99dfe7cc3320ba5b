"""``feature-localizer bench``: per-stage median timings of the pipeline per algorithm."""

from __future__ import annotations

import argparse

import numpy as np

from feature_localizer.cli.common import add_dataset_run_options, chosen_algorithms, print_warnings
from feature_localizer.core.localizer import STAGES
from feature_localizer.evaluation.run import (
    DEFAULT_ALGORITHMS,
    evaluate,
    evaluation_warnings,
    EvaluationInputs,
)
from feature_localizer.io.dataset import load_dataset


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'bench', help='per-stage median timings per algorithm on a dataset',
        description='Localizes the frames of a dataset folder with each algorithm and prints '
                    'the median milliseconds of every pipeline stage (detect, match, '
                    'homography, decompose, refine, total) and the frames per second.')
    add_dataset_run_options(parser, DEFAULT_ALGORITHMS)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    algorithms = chosen_algorithms(args.algorithm, DEFAULT_ALGORITHMS)
    inputs = EvaluationInputs.of(load_dataset(args.dataset))
    print('| algorithm | frames | ' + ' | '.join(f'{s} ms' for s in STAGES) + ' | frames/s |')
    print('| --- | ---: |' + ' ---: |' * (len(STAGES) + 1))
    reports = []
    for name in algorithms:
        report = evaluate(inputs, name, args.every)
        reports.append(report)
        cells = []
        for stage in STAGES:
            values = [f.stage_ms[stage] for f in report.frames if stage in f.stage_ms]
            cells.append(f'{np.median(values):.1f}' if values else '—')
        total = np.median(report.timed_ms) if report.timed_ms else np.nan
        print(f'| {report.algorithm} | {len(report.frames)} | ' + ' | '.join(cells)
              + f' | {1000 / total:.1f} |')
    print_warnings(evaluation_warnings(inputs, reports[0]))
    return 0
