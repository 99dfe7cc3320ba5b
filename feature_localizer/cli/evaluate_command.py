"""``feature-localizer evaluate``: every algorithm over a dataset, against mocap ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from feature_localizer.cli.common import (
    add_dataset_run_options,
    at_least_one,
    chosen_algorithms,
    CommandError,
    number,
    output_file,
    output_folder,
    print_warnings,
    progress_bar,
)
from feature_localizer.core.covariance_calibration import load_covariance_calibration
from feature_localizer.core.flight import LOCALIZER_MODES
from feature_localizer.core.integrity import IntegrityConfig
from feature_localizer.core.prior import given_prior, nadir_camera_pose, PriorError
from feature_localizer.core.tracking import TrackingConfig
from feature_localizer.evaluation.dataset_evaluation import (
    evaluate_dataset,
    OutputPaths,
    write_outputs,
)
from feature_localizer.evaluation.run import DEFAULT_ALGORITHMS


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'evaluate', help='localize every frame of a dataset and compare with ground truth',
        description='Runs the camera frames of a dataset folder through the pipeline for each '
                    'algorithm and compares the poses with the interpolated mocap ground truth. '
                    'Prints a table; writes JSON, CSV, plots and TUM trajectories on request.')
    add_dataset_run_options(parser, DEFAULT_ALGORITHMS)
    parser.add_argument('--json', type=output_file, metavar='OUT',
                        help='results and per-frame records')
    parser.add_argument('--csv', type=output_file, metavar='OUT',
                        help='one row per frame and algorithm')
    parser.add_argument('--plots', type=output_folder, metavar='DIR',
                        help='write the figures here')
    parser.add_argument('--tum', type=output_folder, metavar='DIR',
                        help='write ground_truth.tum and ALGORITHM.tum here (for evo_ape tum)')
    parser.add_argument('--no-integrity', action='store_true',
                        help='report every pose the pipeline finds, without the integrity '
                             'checks (to measure what they reject)')
    parser.add_argument('--covariance-calibration', type=Path, metavar='FILE.yaml',
                        help='variance factors of the pose covariance (from calibrate; '
                             'default: the packaged config/covariance_calibration.yaml)')
    parser.add_argument('--mode', choices=LOCALIZER_MODES, default='frame',
                        help='frame: every frame against the whole map, as the thesis; '
                             "flight: in order, prior-aided by the localizer's own fixes, "
                             "the bag's IMU and Range topics and --initial-pose (never the "
                             'ground truth)')
    parser.add_argument('--no-sensors', action='store_true',
                        help="flight mode: ignore the bag's IMU and Range topics")
    parser.add_argument('--initial-pose', type=number(), nargs=4,
                        metavar=('X', 'Y', 'Z', 'YAW'),
                        help="flight mode: the first frame's prior, a nadir camera at X Y Z "
                             '(m, world) with its image x axis YAW degrees from world x; '
                             'σ 10 %% of Z in position, 15° in yaw, 10° in tilt')
    parser.add_argument('--reanchor-every', type=at_least_one, metavar='N',
                        help="flight mode: between detections, follow each detection's inliers "
                             'into the next frames (map-anchored tracking), re-anchoring by a '
                             f'detection at least every N frames (default '
                             f'{TrackingConfig().reanchor_every})')
    parser.add_argument('--no-tracking', action='store_true',
                        help='flight mode: detect every frame (no map-anchored tracking)')
    parser.add_argument('--background-reanchor', action='store_true',
                        help='flight mode: re-anchor on a second thread while the track goes '
                             'on, as the nodes do (results then depend on timing; default: '
                             'in order, deterministic)')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    algorithms = chosen_algorithms(args.algorithm, DEFAULT_ALGORITHMS)
    if args.mode == 'frame' and (args.no_sensors or args.initial_pose or args.reanchor_every
                                 or args.no_tracking):
        raise CommandError('--no-sensors, --initial-pose, --reanchor-every and --no-tracking '
                           'belong to --mode flight')
    if args.mode == 'frame' and args.background_reanchor:
        raise CommandError('--background-reanchor belongs to --mode flight')
    if args.no_tracking and (args.reanchor_every or args.background_reanchor):
        raise CommandError('--reanchor-every and --background-reanchor set the tracking '
                           '--no-tracking turns off')
    initial = None
    if args.initial_pose:
        x, y, z, yaw = args.initial_pose
        try:
            initial = given_prior(nadir_camera_pose(x, y, z, yaw))
        except PriorError as err:
            raise CommandError(f'--initial-pose: {err}') from None
    evaluation = evaluate_dataset(args.dataset, algorithms, args.every,
                                  lambda name: progress_bar(f'{name:>8}'),
                                  IntegrityConfig(enabled=not args.no_integrity),
                                  load_covariance_calibration(args.covariance_calibration)
                                  if args.covariance_calibration else None,
                                  args.mode, not args.no_sensors, initial,
                                  None if args.no_tracking
                                  else TrackingConfig(reanchor_every=args.reanchor_every
                                                      or TrackingConfig().reanchor_every,
                                                      background=args.background_reanchor))
    print(evaluation.table())
    for line in evaluation.flight_lines():
        print(f'flight mode, {line}')
    print_warnings(evaluation.warnings())
    figures = write_outputs(evaluation, OutputPaths(args.json, args.csv, args.tum, args.plots))
    if args.plots:
        print(f'plots: {args.plots.resolve()} ({len(figures)} figures)')
    return 0
