"""``feature-localizer bench``: per-stage median timings of the pipeline per algorithm.

``--mode flight`` times flight mode; ``--map-sizes`` times it on the dataset's map grown to each
side (`evaluation.large_map`): map load cold and from the cache, resident memory, and the
per-frame time of prior-aided frames against the first size's.
"""

from __future__ import annotations

import argparse

from feature_localizer.cli.common import (
    add_dataset_run_options,
    at_least_one,
    chosen_algorithms,
    CommandError,
    print_warnings,
)
from feature_localizer.core.flight import LOCALIZER_MODES
from feature_localizer.evaluation.dataset_evaluation import evaluate_dataset
from feature_localizer.evaluation.large_map import compare_map_sizes, map_size_table
from feature_localizer.evaluation.report import stage_table
from feature_localizer.evaluation.run import DEFAULT_ALGORITHMS
from feature_localizer.resources import peak_resident_mib


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'bench', help='per-stage median timings per algorithm on a dataset',
        description='Localizes the frames of a dataset folder with each algorithm and prints '
                    'the median milliseconds of every pipeline stage (detect, match, '
                    'homography, decompose, refine, total) and the frames per second. With '
                    '--map-sizes (flight mode), the flight runs on the map grown to each side '
                    '(mirrored outwards, its world geometry kept), and the table gives the '
                    "map index's load time cold and from the cache, the resident memory, and "
                    'the median time of the frames that ran prior-aided on every size, as a '
                    'ratio to the first size; global-search frames apart.')
    add_dataset_run_options(parser, DEFAULT_ALGORITHMS)
    parser.add_argument('--mode', choices=LOCALIZER_MODES, default='frame',
                        help='frame (default) or flight mode')
    parser.add_argument('--map-sizes', type=at_least_one, nargs='+', metavar='PX',
                        help='flight mode: grow the map to each of these sides, e.g. 1500 '
                             '10000')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    algorithms = chosen_algorithms(args.algorithm, DEFAULT_ALGORITHMS)
    if args.map_sizes:
        if args.mode != 'flight':
            raise CommandError('--map-sizes times flight mode: give --mode flight')
        runs = compare_map_sizes(args.dataset, algorithms, args.map_sizes, args.every)
        print(map_size_table(runs))
        print(f'peak resident memory of this run: {peak_resident_mib():.0f} MiB')
        return 0
    evaluation = evaluate_dataset(args.dataset, algorithms, args.every, mode=args.mode)
    print(stage_table(evaluation.reports))
    print_warnings(evaluation.warnings())
    return 0
