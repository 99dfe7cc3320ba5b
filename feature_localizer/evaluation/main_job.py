"""The main job: the default flights rendered (if missing), every algorithm evaluated on them.

For each scenario of `FLIGHTS` the dataset folder ``BAGS/NAME/`` is rendered unless it holds a
bag already, then it is evaluated as ``feature-localizer evaluate`` evaluates a dataset
(`dataset_evaluation`), every `DEFAULT_ALGORITHMS` algorithm on every n-th frame (about 75
frames a flight, so the whole job stays within minutes); ``z_sweep`` once more without the
integrity checks, to show what they cost, the ``envelope`` flight in frame mode and in flight
mode, and the adversarial set (`adversarial`) with and without the checks. Writes
``RESULTS/NAME/`` (JSON, plots, TUM trajectories) and ``RESULTS/results.md``.
``feature-localizer main`` (``make main``) runs it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
import time

from feature_localizer.core.integrity import IntegrityConfig
from feature_localizer.evaluation.adversarial import build_cases, outcome_table, run_cases
from feature_localizer.evaluation.dataset_evaluation import (
    DatasetEvaluation,
    evaluate_dataset,
    OutputPaths,
    write_outputs,
)
from feature_localizer.evaluation.integrity_cost import integrity_cost, integrity_cost_table
from feature_localizer.evaluation.report import scale_bin_table
from feature_localizer.evaluation.run import DEFAULT_ALGORITHMS
from feature_localizer.sim.flight_writer import remove_bag, write_flight
from feature_localizer.sim.scenario import load_scenario

#: Scenario → evaluate every n-th frame (about 75 frames each at the manifests' lengths).
FLIGHTS = {'hover_rotate': 10, 'z_sweep': 8, 'survey': 16}
#: Flight mode's envelope: every n-th frame (100 of 801), in frame mode and flight mode.
ENVELOPE_EVERY = 8
#: Views of each adversarial case.
ADVERSARIAL_VIEWS = 4


def _integrity_cost_section(folder: Path, every: int, evaluation: DatasetEvaluation) -> str:
    without = evaluate_dataset(folder, DEFAULT_ALGORITHMS, every,
                               integrity=IntegrityConfig(enabled=False))
    costs = [integrity_cost(off, on) for off, on in zip(without.reports, evaluation.reports,
                                                           strict=True)]
    return ('What the integrity checks cost, the same frames without and with them (kept: '
            'correct without the checks and still reported with them):\n\n'
            f'{integrity_cost_table(costs)}\n')


def _adversarial_section() -> str:
    cases = build_cases(views=ADVERSARIAL_VIEWS)
    without = run_cases(cases, DEFAULT_ALGORITHMS, IntegrityConfig(enabled=False))
    with_checks = run_cases(cases, DEFAULT_ALGORITHMS)
    return (f'### adversarial set ({ADVERSARIAL_VIEWS} views a case; '
            '`feature-localizer experiment adversarial`)\n\n'
            f'{outcome_table(with_checks, without)}\n')


def _render_if_missing(name: str, folder: Path, say: Callable[[str], None]) -> None:
    if not (folder / 'bag' / 'metadata.yaml').is_file():
        say(f'rendering {name} into {folder} ...')
        remove_bag(folder / 'bag')  # a half-written bag of an interrupted run
        rendered = write_flight(load_scenario(name), folder)
        say(f'  {rendered.frames} frames in {rendered.seconds:.0f} s')


def _envelope_section(folder: Path, out: Path, say: Callable[[str], None]) -> str:
    """Evaluate the envelope flight in frame mode and in flight mode (IMU and range on)."""
    _render_if_missing('envelope', folder, say)
    section = ('### envelope (descent 416 → 52 m: frame/map GSD 4.5 → 0.57, 2.25 yaw turns, '
               f'tilt to 20°; every {ENVELOPE_EVERY}th frame)\n\n')
    for mode in ('frame', 'flight'):
        def progress(algorithm: str, mode: str = mode) -> None:
            say(f'evaluating {algorithm} on envelope in {mode} mode ...')

        # every 8th frame, 0.4 s apart: flight mode's detections (tracking, for frames a
        # camera's period apart, is measured on survey_30hz: docs/flight.md)
        evaluation = evaluate_dataset(folder, DEFAULT_ALGORITHMS, ENVELOPE_EVERY, progress,
                                      mode=mode, tracking=None)
        (out / mode).mkdir(parents=True, exist_ok=True)
        write_outputs(evaluation, OutputPaths(json=out / mode / 'evaluation.json'))
        section += f'{mode} mode:\n\n{evaluation.table()}\n'
        for line in evaluation.flight_lines():
            section += f'\n- {line}\n'
        section += '\n'
    return section


def run_main_job(results: Path, bags: Path, say: Callable[[str], None] = print) -> str:
    """Run the job, telling its progress through ``say``; return the results (Markdown)."""
    started = time.perf_counter()
    sections = []
    for name, every in FLIGHTS.items():
        folder = bags / name
        _render_if_missing(name, folder, say)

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
            say(f'evaluating {name} again without the integrity checks ...')
            section += f'\n{_integrity_cost_section(folder, every, evaluation)}\n'
        sections.append(section)
    sections.append(_envelope_section(bags / 'envelope', results / 'envelope', say))
    say('localizing the adversarial set with and without the integrity checks ...')
    sections.append(_adversarial_section())
    elapsed = time.perf_counter() - started
    text = '\n'.join(sections) + f'\n(evaluated in {elapsed / 60:.1f} min)\n'
    results.mkdir(parents=True, exist_ok=True)
    (results / 'results.md').write_text(text, encoding='utf-8')
    return text
