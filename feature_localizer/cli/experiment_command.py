"""``feature-localizer experiment scale|rotation``: where matching breaks down, per algorithm."""

from __future__ import annotations

import argparse
from dataclasses import asdict

from feature_localizer.cli.common import (
    add_algorithm_list_option,
    at_least_one,
    chosen_algorithms,
    CommandError,
    number,
    output_figure,
    output_file,
    progress_bar,
)
from feature_localizer.core.flight import LOCALIZER_MODES
from feature_localizer.core.integrity import IntegrityConfig
from feature_localizer.evaluation.adversarial import build_cases, outcome_table, run_cases
from feature_localizer.evaluation.experiments import (
    breakdown,
    KINDS,
    MAP_HEIGHT_M,
    PriorOffset,
    sweep,
)
from feature_localizer.evaluation.run import DEFAULT_ALGORITHMS
from feature_localizer.io.json_file import write_json


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'experiment', help='scale (0.5–6×, flight mode 0.25–6×), rotation (0–180°) or tilt '
                           '(0–45°) sweep on a rendered orthophoto, or the adversarial set '
                           'of the integrity checks',
        description='Renders nadir views of the NEON orthophoto at each scale change (frame '
                    f"height over the map's {MAP_HEIGHT_M} m) or yaw difference, localizes "
                    'them with each algorithm and reports the breakdown point: the largest '
                    'value up to which at least 90 %% of the trials were correct (pose within '
                    '2 %% of the height and 2°).')
    parser.add_argument('kind', choices=(*KINDS, 'adversarial'),
                        help='adversarial: views a wrong pose is easy to get from (another '
                             'scene, blank, low texture, a half-covered map, repeated texture, '
                             'motion blur), with the integrity checks and without')
    add_algorithm_list_option(parser, DEFAULT_ALGORITHMS)
    parser.add_argument('--values', type=number(), nargs='+', metavar='V',
                        help='scales or angles to test (default 0.5–6 by 0.25, or 0–180 by 15)')
    parser.add_argument('--trials', type=at_least_one, default=4,
                        help='views per value, or per adversarial case (default 4)')
    parser.add_argument('--mode', choices=LOCALIZER_MODES, default='frame',
                        help='frame: against a camera-sized map, as the thesis; flight: '
                             'against the whole orthophoto, each view with a prior off its '
                             'true pose (5 %% of height sideways and in height, 10° yaw, '
                             '5° tilt)')
    parser.add_argument('--json', type=output_file, metavar='OUT')
    parser.add_argument('--plot', type=output_figure, metavar='OUT.png')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    if args.kind == 'scale' and args.values and min(args.values) <= 0:
        raise CommandError(f'--values: scale changes must be > 0, got {min(args.values):g}')
    algorithms = chosen_algorithms(args.algorithm, DEFAULT_ALGORITHMS)
    if args.kind == 'adversarial':
        if args.mode != 'frame':
            raise CommandError('--mode: the adversarial set runs in frame mode')
        return _adversarial(args, algorithms)
    offset = PriorOffset()
    if args.mode == 'flight':
        print(f'flight mode: {offset.describe()}')
    results = sweep(args.kind, algorithms, args.values, args.trials,
                    progress=progress_bar(args.kind), mode=args.mode, offset=offset)
    start = 1.0 if args.kind == 'scale' else 0.0
    unit = '×' if args.kind == 'scale' else '°'
    values = [p.value for p in next(iter(results.values()))]
    print('| algorithm | breakdown | false fixes | '
          + ' | '.join(f'{v:g}{unit}' for v in values) + ' |')
    print('| --- | ---: | ---: |' + ' ---: |' * len(values))
    for name, points in results.items():
        point = breakdown(points, start)
        cells = [f'{100 * p.correct_rate:.0f} % / {p.median_matches:.0f}' for p in points]
        print(f"| {name} | {'—' if point is None else f'{point:g}{unit}'} | "
              f'{sum(p.false_fixes for p in points)} | ' + ' | '.join(cells) + ' |')
    print('| map covers (median share of the view) | | | '
          + ' | '.join(f'{100 * p.coverage:.0f} %' for p in next(iter(results.values())))
          + ' |')
    print('(cells: correct trials / median ratio-test matches; false fixes: trials localized '
          'more than 5 % of the height or 5° off, over all values)')
    if args.json:
        write_json(args.json, [{'algorithm': name, 'breakdown': breakdown(points, start),
                                'points': [asdict(p) | {'correct_rate': p.correct_rate}
                                           for p in points]}
                               for name, points in results.items()])
    if args.plot:
        from feature_localizer.evaluation.plots import write_sweep_figure

        print(f'plot: {write_sweep_figure(args.plot, args.kind, results)}')
    return 0


def _adversarial(args: argparse.Namespace, algorithms: list[str]) -> int:
    if args.values or args.plot:
        raise CommandError('--values and --plot: the adversarial set has no swept value')
    cases = build_cases(views=args.trials)
    without = run_cases(cases, algorithms, IntegrityConfig(enabled=False),
                        progress_bar('without checks'))
    with_checks = run_cases(cases, algorithms, progress=progress_bar('with checks'))
    print(outcome_table(with_checks, without))
    print('(false fixes: localized more than 5 % of the height or 5° off, or localized at all '
          'where the map holds no pose: other_scene, blank)')
    if args.json:
        write_json(args.json, {'with_checks': [o.document() for o in with_checks],
                               'without_checks': [o.document() for o in without]})
    return 0
