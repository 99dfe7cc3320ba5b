"""The main job: the default flights rendered (if missing), every algorithm evaluated on them.

For each scenario of `FLIGHTS` the dataset folder ``BAGS/NAME/`` is rendered unless it holds a
bag already, then it is evaluated as ``feature-localizer evaluate`` evaluates a dataset
(`dataset_evaluation`), every `DEFAULT_ALGORITHMS` algorithm on every n-th frame (about 75
frames a flight, so the whole job stays within minutes). Writes ``RESULTS/NAME/`` (JSON, plots,
TUM trajectories) and ``RESULTS/results.md``. ``feature-localizer main`` (``make main``) runs it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
import time

from feature_localizer.evaluation.dataset_evaluation import (
    evaluate_dataset,
    OutputPaths,
    write_outputs,
)
from feature_localizer.evaluation.report import scale_bin_table
from feature_localizer.evaluation.run import DEFAULT_ALGORITHMS
from feature_localizer.sim.flight_writer import remove_bag, write_flight
from feature_localizer.sim.scenario import load_scenario

#: Scenario → evaluate every n-th frame (about 75 frames each at the manifests' lengths).
FLIGHTS = {'hover_rotate': 10, 'z_sweep': 8, 'survey': 16}


def run_main_job(results: Path, bags: Path, say: Callable[[str], None] = print) -> str:
    """Run the job, telling its progress through ``say``; return the results (Markdown)."""
    started = time.perf_counter()
    sections = []
    for name, every in FLIGHTS.items():
        folder = bags / name
        if not (folder / 'bag' / 'metadata.yaml').is_file():
            say(f'rendering {name} into {folder} ...')
            remove_bag(folder / 'bag')  # a half-written bag of an interrupted run
            rendered = write_flight(load_scenario(name), folder)
            say(f'  {rendered.frames} frames in {rendered.seconds:.0f} s')

        def progress(algorithm: str, name: str = name, every: int = every) -> None:
            say(f'evaluating {algorithm} on {name} (every {every}th frame) ...')

        evaluation = evaluate_dataset(folder, DEFAULT_ALGORITHMS, every, progress)
        out = results / name
        out.mkdir(parents=True, exist_ok=True)
        write_outputs(evaluation, OutputPaths(json=out / 'evaluation.json', tum=out / 'tum',
                                              plots=out / 'plots'))
        section = f'### {name}\n\n{evaluation.table()}\n'
        for line in evaluation.warnings():
            section += f'\nWarning: {line}\n'
        if name == 'z_sweep':
            section += ('\nCorrect % (position within 2 % of height; frames) per scale change, '
                        'frame GSD / map GSD:\n\n'
                        f'{scale_bin_table(evaluation.reports)}\n')
        sections.append(section)
    elapsed = time.perf_counter() - started
    text = '\n'.join(sections) + f'\n(evaluated in {elapsed / 60:.1f} min)\n'
    results.mkdir(parents=True, exist_ok=True)
    (results / 'results.md').write_text(text, encoding='utf-8')
    return text
