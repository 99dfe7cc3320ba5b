"""``feature-localizer bench``: per-stage median timings of the pipeline per algorithm."""

from __future__ import annotations

import argparse

from feature_localizer.cli.common import add_dataset_run_options, chosen_algorithms, print_warnings
from feature_localizer.evaluation.dataset_evaluation import evaluate_dataset
from feature_localizer.evaluation.report import stage_table
from feature_localizer.evaluation.run import DEFAULT_ALGORITHMS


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
    evaluation = evaluate_dataset(args.dataset, algorithms, args.every)
    print(stage_table(evaluation.reports))
    print_warnings(evaluation.warnings())
    return 0
