"""``feature-localizer calibrate``: fit the pose covariance's calibration on flights."""

from __future__ import annotations

import argparse
from collections.abc import Callable
import shlex

from feature_localizer.cli.common import (
    add_algorithm_list_option,
    at_least_one,
    chosen_algorithms,
    output_file,
    progress_bar,
)
from feature_localizer.core.covariance_calibration import (
    AlgorithmCalibration,
    CHI2_3DOF_95,
    CovarianceCalibration,
    NEAR_SCALE,
    packaged_covariance_calibration,
)
from feature_localizer.core.flight import LOCALIZER_MODES
from feature_localizer.evaluation.covariance_tuning import tune_covariance, write_calibration
from feature_localizer.evaluation.run import DEFAULT_ALGORITHMS, Progress


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'calibrate', help="fit the pose covariance to flights' ground truth",
        description='Runs each algorithm over the datasets with the raw pose covariance and '
                    'fits, per algorithm, the variance factor that puts 95 %% of its localized '
                    f'frames up to a scale change of {NEAR_SCALE:g}× inside their 95 %% '
                    'position ellipsoid, and the exponent of the scale change that does the '
                    'same beyond. Writes a calibration file that evaluate, the experiments and '
                    'the nodes take (--covariance-calibration, covariance_calibration); the '
                    'package ships one (config/covariance_calibration.yaml). Score it on other '
                    'flights with evaluate.')
    parser.add_argument('datasets', nargs='+', metavar='DATASET')
    add_algorithm_list_option(parser, DEFAULT_ALGORITHMS)
    parser.add_argument('--every', type=at_least_one, default=1, metavar='N',
                        help='use every N-th frame only (default 1: all)')
    parser.add_argument('--mode', nargs='+', choices=LOCALIZER_MODES, default=['frame'],
                        help='fit the covariance of these modes (default: frame); a mode not '
                             "fitted keeps the packaged calibration's fits")
    parser.add_argument('--out', type=output_file, required=True, metavar='FILE.yaml')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    algorithms = chosen_algorithms(args.algorithm, DEFAULT_ALGORITHMS)
    packaged = packaged_covariance_calibration()
    fitted = {'frame': dict(packaged.algorithms), 'flight': dict(packaged.flight_algorithms)}
    tuned_on = {'frame': packaged.tuned_on, 'flight': packaged.flight_tuned_on}
    names: list[str] = []
    for mode in dict.fromkeys(args.mode):
        fitted[mode], evaluations = tune_covariance(
            args.datasets, algorithms, args.every, _progress(mode), mode)
        names = [e.name for e in evaluations]
        tuned_on[mode] = tuple(names)
        _print_fits(mode, fitted[mode])
    calibration = CovarianceCalibration(fitted['frame'], tuned_on['frame'], fitted['flight'],
                                        tuned_on['flight'])
    command = ' '.join(['feature-localizer calibrate', *(shlex.quote(n) for n in names),
                        '--algorithm', *algorithms, '--every', str(args.every),
                        '--mode', *dict.fromkeys(args.mode)])
    write_calibration(args.out, calibration, command)
    print(f'(fitted so that 95 % of the errors across the line of sight fall inside their 95 % '
          f'ellipse, and with the floor 95 % of all inside χ²₃ = {CHI2_3DOF_95}); written to '
          f'{args.out}')
    return 0


def _progress(mode: str) -> Callable[[str], Progress | None]:
    return lambda name: progress_bar(f'{mode} {name:>8}')


def _print_fits(mode: str, fits: dict[str, AlgorithmCalibration]) -> None:
    near = f'{NEAR_SCALE:g}×'
    print(f'{mode} mode:')
    print(f'| algorithm | frames ≤ {near} | frames > {near} | variance factor | '
          'scale exponent | scale floor |')
    print('| --- | ---: | ---: | ---: | ---: | ---: |')
    for name, fit in fits.items():
        print(f'| {name} | {fit.frames} | {fit.far_frames} | {fit.variance_factor:.3f} | '
              f'{fit.scale_exponent:.3f} | {100 * fit.scale_floor:.3f} % |')
