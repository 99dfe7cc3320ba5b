"""``feature-localizer calibrate``: fit the pose covariance's variance factors on a flight."""

from __future__ import annotations

import argparse
import shlex

from feature_localizer.cli.common import (
    add_dataset_run_options,
    chosen_algorithms,
    output_file,
    progress_bar,
)
from feature_localizer.core.covariance_calibration import CHI2_3DOF_95
from feature_localizer.evaluation.covariance_tuning import tune_covariance, write_calibration
from feature_localizer.evaluation.run import DEFAULT_ALGORITHMS


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'calibrate', help="fit the pose covariance to a flight's ground truth",
        description='Runs each algorithm over a dataset with the raw pose covariance and fits '
                    'the variance factor per algorithm that puts 95 %% of its localized frames '
                    'inside their 95 %% position ellipsoid. Writes a calibration file that '
                    'evaluate, the experiments and the nodes take (--covariance-calibration, '
                    'covariance_calibration); the package ships one (config/'
                    'covariance_calibration.yaml). Score it on other flights with evaluate.')
    add_dataset_run_options(parser, DEFAULT_ALGORITHMS)
    parser.add_argument('--out', type=output_file, required=True, metavar='FILE.yaml')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    algorithms = chosen_algorithms(args.algorithm, DEFAULT_ALGORITHMS)
    calibration, evaluation = tune_covariance(args.dataset, algorithms, args.every,
                                              lambda name: progress_bar(f'{name:>8}'))
    command = ' '.join(['feature-localizer calibrate', shlex.quote(evaluation.name),
                        '--algorithm', *algorithms, '--every', str(args.every)])
    write_calibration(args.out, calibration, command)
    print('| algorithm | frames | raw: in 95 % ellipsoid | raw NEES | variance factor |')
    print('| --- | ---: | ---: | ---: | ---: |')
    for report in evaluation.reports:
        summary = report.summary()
        print(f"| {report.algorithm} | {calibration.frames[report.algorithm]} | "
              f"{100 * summary['inside_95_ellipsoid']:.0f} % | "
              f"{summary['mean_position_nees']:.2f} | "
              f'{calibration.factor(report.algorithm):.2f} |')
    print(f'(95 % ellipsoid: NEES ≤ χ²₃ = {CHI2_3DOF_95}); written to {args.out}')
    return 0
