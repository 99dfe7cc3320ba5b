"""The main job: the default flights rendered (if missing), every algorithm evaluated on them.

    scripts/with_env python -m feature_localizer.evaluation.main_job [--results DIR]

For each scenario of `FLIGHTS` the dataset folder ``bags/NAME/`` is rendered unless it holds a
bag already, then every `DEFAULT_ALGORITHMS` algorithm is evaluated on every n-th frame (about
75 frames a flight, so the whole job stays within minutes). Writes ``RESULTS/NAME/`` (JSON,
plots, TUM trajectories) and ``RESULTS/results.md``, and prints the results table.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

from feature_localizer.evaluation.plots import write_plots
from feature_localizer.evaluation.report import (
    markdown_table,
    scale_bin_table,
    write_json,
    write_trajectories,
)
from feature_localizer.evaluation.run import (
    DEFAULT_ALGORITHMS,
    evaluate,
    evaluation_warnings,
    EvaluationInputs,
)
from feature_localizer.io.dataset import load_dataset
from feature_localizer.sim.flight_writer import remove_bag, write_flight
from feature_localizer.sim.scenario import load_scenario

#: Scenario → evaluate every n-th frame (about 75 frames each at the manifests' lengths).
FLIGHTS = {'hover_rotate': 10, 'z_sweep': 8, 'survey': 16}


def main(argv: list[str] | None = None) -> int:
    """Run the job; print the tables; exit status 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--results', type=Path, default=Path('results'))
    parser.add_argument('--bags', type=Path, default=Path('bags'))
    args = parser.parse_args(argv)
    started = time.perf_counter()
    sections = []
    for name, every in FLIGHTS.items():
        folder = args.bags / name
        if not (folder / 'bag' / 'metadata.yaml').is_file():
            print(f'rendering {name} into {folder} ...', flush=True)
            remove_bag(folder / 'bag')  # a half-written bag of an interrupted run
            report = write_flight(load_scenario(name), folder)
            print(f'  {report.frames} frames in {report.seconds:.0f} s', flush=True)
        inputs = EvaluationInputs.of(load_dataset(folder))
        reports = []
        for algorithm in DEFAULT_ALGORITHMS:
            print(f'evaluating {algorithm} on {name} (every {every}th frame) ...', flush=True)
            reports.append(evaluate(inputs, algorithm, every))
        out = args.results / name
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / 'evaluation.json', reports)
        write_trajectories(out / 'tum', reports)
        write_plots(out / 'plots', reports, inputs.map_view, name)
        table = f'### {name}\n\n{markdown_table(reports)}\n'
        for line in evaluation_warnings(inputs, reports[0]):
            table += f'\nWarning: {line}\n'
        if name == 'z_sweep':
            table += ('\nCorrect % (position within 2 % of height; frames) per scale change, '
                      'frame GSD / map GSD:\n\n'
                      f'{scale_bin_table(reports)}\n')
        sections.append(table)
    elapsed = time.perf_counter() - started
    text = '\n'.join(sections) + f'\n(evaluated in {elapsed / 60:.1f} min)\n'
    args.results.mkdir(parents=True, exist_ok=True)
    (args.results / 'results.md').write_text(text, encoding='utf-8')
    print('\n' + text)
    print(f'plots: {(args.results).resolve()}/*/plots/')
    return 0


if __name__ == '__main__':
    sys.exit(main())
