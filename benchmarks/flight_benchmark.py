"""Flight mode against frame mode on the same frames, side by side: frames/s and accuracy.

    scripts/with_env python benchmarks/flight_benchmark.py [--scenario survey_30hz]
        [--dataset DIR] [--algorithm ORB SIFT] [--every 1]

For each algorithm, three localizers are given the same frames of one flight, 30 frames to
each in turn (`evaluation.run.evaluate_side_by_side`, so a change of the machine's speed during
the run hits all three alike): frame mode; flight mode detecting every frame
(``tracking=None``); and flight mode with its map-anchored tracking (the default). Frames/s
are frames over the sum of their pipeline times (the frame's ``ms``, as `evaluate` reports it:
decoding and undistortion are done once for the three and not counted). Beside them, correct
and false fixes (`evaluation.criteria`), the position RMSE, the share of errors inside their
95 % ellipsoid, and, on the frames the third tracked, their RMSE against the second's
detections of the same frames. ``--dataset`` takes a dataset folder; otherwise
``--scenario`` is rendered (30 s) into a temporary one.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import tempfile

from feature_localizer.core.ground_truth import rmse
from feature_localizer.evaluation.run import (
    AlgorithmReport,
    evaluate_side_by_side,
    EvaluationInputs,
    Variant,
)
from feature_localizer.io.dataset import load_dataset
from feature_localizer.sim.flight_writer import write_flight
from feature_localizer.sim.scenario import load_scenario

#: The rows of each algorithm: name, variant.
VARIANTS = (('frame', Variant('frame')),
            ('flight, detecting every frame', Variant('flight', tracking=None)),
            ('flight (tracking)', Variant('flight')))


def frames_per_second(report: AlgorithmReport) -> float:
    """Frames over the sum of their pipeline times."""
    times = report.timed_ms
    return len(times) / (sum(times) / 1000.0) if times else 0.0


def tracked_against_detected(tracking: AlgorithmReport, detecting: AlgorithmReport
                             ) -> tuple[float, float, int]:
    """RMSE (share of height) of the tracked frames' poses and of the same frames detected."""
    pairs = [(tracked.position_error_rel_height, detected.position_error_rel_height)
             for tracked, detected in zip(tracking.frames, detecting.frames, strict=True)
             if tracked.mode == 'track' and tracked.position_error_rel_height is not None
             and detected.position_error_rel_height is not None]
    return (rmse([t for t, _ in pairs]), rmse([d for _, d in pairs]), len(pairs))


def table(inputs: EvaluationInputs, algorithms: list[str], every: int) -> list[str]:
    """Return the table's lines, and the tracked-against-detected line of each algorithm."""
    lines = ['| algorithm | mode | frames/s | × frame mode | correct % | false fixes | '
             'pos RMSE % h | in 95 % ellipsoid | tracked frames |',
             '| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |']
    notes = []
    for algorithm in algorithms:
        reports = evaluate_side_by_side(inputs, algorithm,
                                        tuple(variant for _, variant in VARIANTS), every)
        base = frames_per_second(reports[0])
        for (name, _), report in zip(VARIANTS, reports, strict=True):
            summary, fps = report.summary(), frames_per_second(report)
            tracked = report.flight_counts['modes']['track'] if report.mode == 'flight' else '—'
            lines.append(f'| {report.algorithm} | {name} | {fps:.1f} | {fps / base:.2f} | '
                         f'{100 * summary["correct_rate"]:.0f} | {summary["false_fixes"]} | '
                         f'{100 * summary["position_rmse_rel_height"]:.3f} | '
                         f'{100 * summary["inside_95_ellipsoid"]:.0f} % | '
                         f'{tracked} |')
        tracked_rmse, detected_rmse, count = tracked_against_detected(reports[2], reports[1])
        notes.append(f'{algorithm}: the {count} tracked frames {100 * tracked_rmse:.3f} % of '
                     f'height, the same frames detected {100 * detected_rmse:.3f} % '
                     f'({tracked_rmse / detected_rmse:.2f}×)')
    return lines + [''] + notes


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', default='survey_30hz',
                        help="a scenario's name (bags/NAME.yaml) or a manifest's path")
    parser.add_argument('--dataset', type=Path, default=None)
    parser.add_argument('--algorithm', nargs='+', default=['ORB', 'SIFT'])
    parser.add_argument('--every', type=int, default=1)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.dataset
        if folder is None:
            scenario = load_scenario(args.scenario, duration_s=30.0)
            folder = Path(scratch) / scenario.name  # a manifest's path too, not only a name
            write_flight(scenario, folder)
        inputs = EvaluationInputs.of(load_dataset(folder))
        print(f'{folder.name}: {inputs.frame_count} frames, every {args.every}')
        print('\n'.join(table(inputs, args.algorithm, args.every)))


if __name__ == '__main__':
    main()
