"""``feature-localizer main``: the main job (`evaluation.main_job`), what ``make main`` runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from feature_localizer.cli.common import output_folder


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'main', help='render the default flights if missing and evaluate every algorithm',
        description='The main job: renders the three default flights (hover_rotate, z_sweep, '
                    'survey) into BAGS/NAME/ unless they are there, evaluates every default '
                    'algorithm on them as `evaluate` does, writes RESULTS/NAME/ (JSON, plots, '
                    'TUM trajectories) and RESULTS/results.md, and prints the results tables.')
    parser.add_argument('--results', type=output_folder, default='results', metavar='DIR',
                        help='where the results go (default results/)')
    parser.add_argument('--bags', type=Path, default=Path('bags'), metavar='DIR',
                        help='where the dataset folders are, or are rendered (default bags/)')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    from feature_localizer.evaluation.main_job import run_main_job

    text = run_main_job(args.results, args.bags, lambda line: print(line, flush=True))
    print('\n' + text)
    print(f'plots: {args.results.resolve()}/*/plots/')
    return 0
