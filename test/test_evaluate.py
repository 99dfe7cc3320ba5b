"""`feature-localizer evaluate` on a short rendered flight: JSON shape and values, plots, TUM."""

from __future__ import annotations

import json
from pathlib import Path
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from feature_localizer.core.flight import FLIGHT_COUNTERS
from feature_localizer.core.ground_truth import read_tum
from feature_localizer.io.dataset import load_dataset
from feature_localizer.sim.scenario import load_scenario

pytestmark = pytest.mark.slow

SUMMARY_KEYS = {'algorithm': str, 'frames': int, 'localized': int, 'success_rate': float,
                'position_rmse_m': float, 'position_rmse_rel_height': float,
                'yaw_rmse_deg': float, 'tilt_rmse_deg': float, 'median_ms': float,
                'mean_inlier_ratio': float, 'correct_rate': float, 'false_fixes': int,
                'frames_with_covariance': int, 'inside_95_ellipsoid': float,
                'mean_position_nees': float}
FRAME_KEYS = {'index': int, 'stamp': float, 'height_m': float, 'scale': float,
              'yaw_gt_deg': float, 'features_map': int, 'features_frame': int,
              'matches_ratio': int, 'inliers': int, 'inlier_ratio': float, 'localized': bool,
              'ms': float}


@pytest.fixture(scope='module')
def sweep(rendered_flight) -> Path:
    """z_sweep shortened to 3 s: the camera goes 0.3 m → 2.4 m → 0.3 m (scale change 0.5–4×)."""
    return rendered_flight('z_sweep', 3.0)


@pytest.fixture(scope='module')
def evaluated(sweep, tmp_path_factory):
    out = tmp_path_factory.mktemp('evaluated')
    command = shutil.which('feature-localizer')
    assert command is not None
    run = subprocess.run([command, 'evaluate', str(sweep), '--algorithm', 'ORB', 'SIFT',
                          '--every', '2', '--json', str(out / 'e.json'), '--csv',
                          str(out / 'e.csv'), '--plots', str(out / 'plots'), '--tum',
                          str(out / 'tum')], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    return run, out


def test_json_has_the_documented_shape_for_each_algorithm(evaluated):
    _, out = evaluated
    documents = json.loads((out / 'e.json').read_text())
    assert [d['algorithm'] for d in documents] == ['ORB', 'SIFT']
    for document in documents:
        for key, kind in SUMMARY_KEYS.items():
            assert isinstance(document[key], kind), key
        assert document['frames'] == len(document['per_frame']) == 31  # 61 frames, every 2nd
        for frame in document['per_frame']:
            for key, kind in FRAME_KEYS.items():
                assert isinstance(frame[key], kind), key
            for key in ('position_error_m', 'yaw_error_deg'):
                assert frame[key] is None or isinstance(frame[key], float)
            assert frame['localized'] == (frame['position_error_m'] is not None)
        assert [f['index'] for f in document['per_frame']] == list(range(0, 61, 2))


def test_each_localized_frame_has_its_covariance_error_vector_and_verdicts(evaluated):
    _, out = evaluated
    for document in json.loads((out / 'e.json').read_text()):
        correct = false_fixes = inside = 0
        for frame in document['per_frame']:
            if not frame['localized']:
                assert frame['covariance'] is None and frame['position_error_xyz_m'] is None
                continue
            covariance = np.array(frame['covariance'])
            assert covariance.shape == (6, 6) and np.all(np.linalg.eigvalsh(covariance) > 0)
            error = np.array(frame['position_error_xyz_m'])
            assert np.linalg.norm(error) == pytest.approx(frame['position_error_m'], rel=1e-9)
            nees = error @ np.linalg.solve(covariance[:3, :3], error)
            assert frame['position_nees'] == pytest.approx(nees, rel=1e-9)
            inside += nees <= 7.815
            relative, rotation = frame['position_error_rel_height'], frame['rotation_error_deg']
            correct += relative <= 0.02 and rotation <= 2.0
            false_fixes += relative > 0.05 or rotation > 5.0
        assert document['correct_rate'] == correct / document['frames']
        assert document['false_fixes'] == false_fixes
        assert document['inside_95_ellipsoid'] == inside / document['localized']
    table = evaluated[0].stdout
    assert '| correct % | false fixes |' in table and '| in 95 % ellipsoid | NEES |' in table


def test_every_frame_names_the_check_that_decided_it(evaluated):
    known = {'decode', 'features', 'homography', 'decomposition', 'covariance', 'spread',
             'uniqueness', 'uncertainty'}
    for document in json.loads((evaluated[1] / 'e.json').read_text()):
        for frame in document['per_frame']:
            if frame['localized']:
                assert frame['check'] is None and frame['failure'] is None
                assert 0.0 < frame['inlier_spread'] <= 1.0
            else:
                assert frame['check'] in known and frame['failure'], frame


def test_the_checks_switched_off_report_every_pose_the_pipeline_finds(sweep, evaluated,
                                                                      tmp_path):
    out = tmp_path / 'off.json'
    run = subprocess.run([shutil.which('feature-localizer'), 'evaluate', str(sweep),
                          '--algorithm', 'ORB', '--every', '2', '--no-integrity', '--json',
                          str(out)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    off = json.loads(out.read_text())  # one algorithm: its document, not a list
    on = json.loads((evaluated[1] / 'e.json').read_text())[0]
    assert all(f['check'] not in ('spread', 'uniqueness', 'uncertainty', 'covariance')
               for f in off['per_frame'])
    # the checks only take poses away, and only poses they name a reason for
    for f_off, f_on in zip(off['per_frame'], on['per_frame'], strict=True):
        assert f_on['localized'] <= f_off['localized']
        if f_off['localized'] and not f_on['localized']:
            assert f_on['check'] in ('spread', 'uniqueness', 'uncertainty', 'covariance')
    assert on['false_fixes'] <= off['false_fixes']


def test_calibrate_writes_a_fit_that_evaluate_takes(sweep, tmp_path):
    from feature_localizer.core.covariance_calibration import load_covariance_calibration

    calibration = tmp_path / 'calibration.yaml'
    command = shutil.which('feature-localizer')
    run = subprocess.run([command, 'calibrate', str(sweep), '--algorithm', 'ORB', '--every',
                          '2', '--mode', 'frame', 'flight', '--out', str(calibration)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    fit = load_covariance_calibration(calibration)
    assert fit.tuned_on == (sweep.name,) and set(fit.algorithms) == {'ORB'}
    assert set(fit.flight_algorithms) == {'ORB'} and fit.flight_tuned_on == (sweep.name,)
    assert run.stdout.count('| ORB |') == 2 and 'flight mode:' in run.stdout
    assert 'fitted by: feature-localizer calibrate' in calibration.read_text()
    raw = tmp_path / 'raw.yaml'
    raw.write_text('algorithms: {}\n', encoding='utf-8')  # no fits: the raw covariance

    def evaluated(mode: str, covariance: Path) -> dict:
        out = tmp_path / f'{mode}_{covariance.stem}.json'
        run = subprocess.run([command, 'evaluate', str(sweep), '--algorithm', 'ORB', '--every',
                              '2', '--mode', mode, '--covariance-calibration', str(covariance),
                              '--json', str(out)], capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stderr
        document = json.loads(out.read_text())
        assert document['frames_with_covariance'] > 10
        return document

    # frame mode: evaluated with the fit, the frames it saw fall inside their ellipsoid as fitted
    assert 0.85 <= evaluated('frame', calibration)['inside_95_ellipsoid'] <= 1.0
    # flight mode takes its own fit: the covariance feeds back into the flight (the gate, the
    # track's windows), so later frames differ between runs, but a first global search is the
    # same measurement in both, its covariance scaled by the flight fit's factor, and its
    # position's floored along the line of sight (this nadir sweep's: vertical, the height long)
    fitted, unfitted = evaluated('flight', calibration), evaluated('flight', raw)
    first = [next(f for f in run['per_frame'] if f['localized']) for run in (fitted, unfitted)]
    assert first[0]['index'] == first[1]['index'] and first[0]['mode'] == 'global'
    flight_fit = fit.flight_algorithms['ORB']
    factor = flight_fit.factor(1.0 / first[0]['scale'])
    assert factor != pytest.approx(fit.algorithms['ORB'].factor(1.0 / first[0]['scale']))
    with_fit, without = (np.array(f['covariance']) for f in first)
    assert with_fit[3:, 3:] == pytest.approx(factor * without[3:, 3:], rel=0.02)
    floor = with_fit[:3, :3] - factor * without[:3, :3]
    height = first[0]['height_m']
    assert floor[2, 2] == pytest.approx((flight_fit.scale_floor * height) ** 2, rel=0.05,
                                        abs=1e-3 * factor * without[2, 2])
    assert np.abs(floor[:2, :]).max() <= 0.1 * floor[2, 2] + 1e-3 * factor * without[2, 2]
    broken = tmp_path / 'broken.yaml'
    broken.write_text('algorithms: {ORB: {variance_factor: -1}}\n', encoding='utf-8')
    run = subprocess.run([command, 'evaluate', str(sweep), '--covariance-calibration',
                          str(broken)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 2 and 'algorithms.ORB.variance_factor' in run.stderr, run.stderr


def test_values_agree_with_the_rendered_ground_truth(evaluated, sweep):
    """Heights and scales are the renderer's; errors small where the geometry says so."""
    _, out = evaluated
    scenario = load_scenario('z_sweep', duration_s=3.0)
    documents = json.loads((out / 'e.json').read_text())
    sift = next(d for d in documents if d['algorithm'] == 'SIFT')
    assert sift['success_rate'] >= 0.9 and sift['position_rmse_rel_height'] < 0.01
    assert sift['yaw_rmse_deg'] < 0.5
    for document in documents:
        # up to a 2× scale change every algorithm is accurate (ORB degrades beyond 2.5×)
        near = [f for f in document['per_frame'] if 1 / f['scale'] <= 2.0]
        assert len(near) >= 10 and all(f['localized'] for f in near)
        assert max(f['position_error_m'] / f['height_m'] for f in near) < 0.01
        for frame in document['per_frame']:
            t = frame['stamp'] - scenario.start_time_s
            camera = scenario.trajectory.pose(t) @ scenario.mocap.T_body_cam
            assert frame['height_m'] == pytest.approx(camera.t[2], abs=1e-6)
            # same focal length for both cameras: the scale is map height over frame height
            assert frame['scale'] == pytest.approx(0.6 / camera.t[2], rel=0.01)
            assert frame['inliers'] <= frame['matches_ratio'] <= frame['features_frame']
    summary_line = next(line for line in evaluated[0].stdout.splitlines()
                        if line.startswith('| SIFT'))
    assert '| 31 | ' in summary_line


def test_plots_are_non_empty_images(evaluated):
    run, out = evaluated
    names = {p.name for p in (out / 'plots').iterdir()}
    assert names == {'counts_ORB.png', 'counts_SIFT.png', 'matches_vs_scale.png',
                     'matches_vs_yaw.png', 'position_error.png', 'trajectory.png'}
    for name in names:
        image = cv2.imread(str(out / 'plots' / name))
        assert image is not None and image.shape[0] > 200 and image.shape[1] > 300
        assert image.std() > 10  # not a blank canvas
    assert str((out / 'plots').resolve()) in run.stdout


def test_tum_files_parse_and_line_up_with_the_ground_truth(evaluated, sweep):
    _, out = evaluated
    stamps_true, truth = read_tum(out / 'tum' / 'ground_truth.tum')
    stamps_est, estimated = read_tum(out / 'tum' / 'SIFT.tum')
    assert len(stamps_true) == 31 and set(stamps_est) <= set(stamps_true)
    track = load_dataset(sweep).ground_truth().track
    for stamp, T in zip(stamps_true, truth, strict=True):
        assert np.allclose(T.t, track.interpolate(stamp).t, atol=1e-6)
    positions = {s: T.t for s, T in zip(stamps_true, truth, strict=True)}
    errors = [np.linalg.norm(T.t - positions[s]) for s, T in zip(stamps_est, estimated,
                                                                   strict=True)]
    assert max(errors) < 0.02


def test_csv_has_a_row_per_frame_and_algorithm(evaluated):
    _, out = evaluated
    lines = (out / 'e.csv').read_text().splitlines()
    assert lines[0].startswith('algorithm,index,stamp,')
    assert len(lines) == 1 + 2 * 31


def test_unknown_algorithm_is_refused_before_any_work(sweep):
    run = subprocess.run([shutil.which('feature-localizer'), 'evaluate', str(sweep),
                          '--algorithm', 'ORB', '--algorithm', 'NOPE'],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "unknown feature algorithm 'NOPE'" in run.stderr


def test_breakdown_is_the_last_value_before_the_first_failing_one():
    from feature_localizer.evaluation.experiments import breakdown, SweepPoint

    points = [SweepPoint(v, 10, c, 0.0, 0.0) for v, c in
              [(0.5, 10), (1.0, 10), (1.5, 9), (2.0, 10), (2.5, 8), (3.0, 10)]]
    assert breakdown(points, 1.0) == 2.0  # 2.5 fails (80 %), so 3.0 does not count
    assert breakdown([SweepPoint(1.0, 4, 3, 0.0, 0.0)], 1.0) is None


def test_scale_experiment_finds_sift_correct_where_the_geometry_allows(tmp_path):
    out = tmp_path / 'scale.json'
    plot = tmp_path / 'scale.png'
    run = subprocess.run([shutil.which('feature-localizer'), 'experiment', 'scale',
                          '--algorithm', 'SIFT', '--values', '1', '2', '--trials', '2',
                          '--json', str(out), '--plot', str(plot)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    (result,) = json.loads(out.read_text())
    assert result['algorithm'] == 'SIFT' and result['breakdown'] == 2.0
    assert [p['value'] for p in result['points']] == [1.0, 2.0]
    assert all(p['correct_rate'] == 1.0 and p['trials'] == 2 for p in result['points'])
    # a frame twice as high sees the map's area at half the size: fewer matches
    assert result['points'][1]['median_matches'] < result['points'][0]['median_matches']
    assert '| SIFT | 2× |' in run.stdout
    image = cv2.imread(str(plot))
    assert image is not None and image.std() > 10


def test_the_adversarial_set_gives_no_false_fix_with_the_checks_and_some_without(tmp_path):
    """No false fix with the checks; without them some: the set is adversarial.

    The views and their truth are rendered, so the truth is exact.
    """
    out = tmp_path / 'adversarial.json'
    run = subprocess.run([shutil.which('feature-localizer'), 'experiment', 'adversarial',
                          '--algorithm', 'SIFT', 'ORB', '--trials', '4', '--json', str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    result = json.loads(out.read_text())
    cases = {o['case'] for o in result['with_checks']}
    assert cases == {'other_scene', 'blank', 'low_texture', 'half_covered_map',
                     'repeated_texture', 'motion_blur'}
    assert sum(o['false_fixes'] for o in result['without_checks']) > 0
    assert all(o['false_fixes'] == 0 for o in result['with_checks'])
    for o in result['with_checks']:  # every view is a fix or a rejection with its check
        assert o['localized'] + sum(o['rejected_by'].values()) == o['views'] == 4
    assert '| repeated_texture | SIFT | 4 |' in run.stdout


def test_bench_prints_a_row_of_stage_medians_per_algorithm(sweep):
    run = subprocess.run([shutil.which('feature-localizer'), 'bench', str(sweep),
                          '--algorithm', 'ORB', '--every', '6'],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    header, _, row = run.stdout.strip().splitlines()
    assert 'detect ms' in header and 'refine ms' in header and 'frames/s' in header
    cells = [c.strip() for c in row.strip('|').split('|')]
    assert cells[0] == 'ORB' and cells[1] == '11'
    detect, total = float(cells[2]), float(cells[7])
    assert 0 < detect < total


def test_a_dataset_from_another_tool_ros1_transformstamped_rgb_is_evaluated(sweep, tmp_path):
    """Another writer's folder: a ROS 1 bag, rgb8 frames, mocap as TransformStamped."""
    import cv2 as opencv

    from feature_localizer.io.bag_reader import BagReader
    from feature_localizer.io.bag_writer import BagWriter
    from feature_localizer.io.image_messages import image_to_array
    from feature_localizer.io.pose_messages import pose_of_message

    foreign = tmp_path / 'foreign'
    shutil.copytree(sweep, foreign, ignore=shutil.ignore_patterns('bag'))
    with BagReader(sweep / 'bag') as source, BagWriter(foreign / 'bag.bag', 'ros1') as bag:
        for item in source.messages(['/cam0/image_raw', '/vicon/mav/pose']):
            header = item.message.header
            stamp = header.stamp.sec * 10**9 + header.stamp.nanosec
            if item.topic == '/cam0/image_raw':
                rgb = opencv.cvtColor(image_to_array(item.message), opencv.COLOR_GRAY2RGB)
                bag.write(item.topic, item.timestamp_ns, bag.build.image(stamp, 'cam0', rgb,
                                                                         'rgb8'))
            else:
                _, T = pose_of_message(item.message)
                bag.write(item.topic, item.timestamp_ns,
                          bag.build.transform_stamped(stamp, 'mocap', 'mav', T))
    run = subprocess.run([shutil.which('feature-localizer'), 'evaluate', str(foreign),
                          '--algorithm', 'SIFT', '--every', '6', '--json',
                          str(tmp_path / 'e.json')], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    document = json.loads((tmp_path / 'e.json').read_text())
    assert document['frames'] == 11 and document['success_rate'] == 1.0
    assert document['position_rmse_rel_height'] < 0.01


def test_flight_mode_with_tracking_follows_fixes_between_detections(rendered_flight, tmp_path):
    """``--reanchor-every N``: tracked frames between detections, re-anchored within N frames.

    The hover turns 4.5° a frame here (3 turns in 12 s at 20 Hz), within what is tracked.
    """
    hover = rendered_flight('hover_rotate', 12.0)
    command = shutil.which('feature-localizer')
    out = tmp_path / 'tracked.json'
    run = subprocess.run([command, 'evaluate', str(hover), '--algorithm', 'ORB', '--mode',
                          'flight', '--reanchor-every', '4', '--json', str(out)],
                         capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    frames = json.loads(out.read_text())['per_frame']  # one algorithm: its document
    modes = [f['mode'] for f in frames]
    assert modes.count('track') >= len(frames) // 2
    assert max(len(r) for r in ''.join('t' if m == 'track' else ' ' for m in modes).split()) <= 4
    assert all(f['localized'] and f['position_error_rel_height'] < 0.02 for f in frames)
    assert 'track ' in run.stdout  # the flight line counts the tracked frames
    for flags in (['--reanchor-every', '4'], ['--no-tracking']):  # frame mode refuses them
        refused = subprocess.run([command, 'evaluate', str(hover), *flags],
                                 capture_output=True, text=True, timeout=600)
        assert refused.returncode == 2 and flags[0] in refused.stderr
    both = subprocess.run([command, 'evaluate', str(hover), '--mode', 'flight', '--no-tracking',
                           '--reanchor-every', '4'], capture_output=True, text=True,
                          timeout=600)
    assert both.returncode == 2 and '--no-tracking' in both.stderr


@pytest.mark.slow
def test_side_by_side_each_variant_gives_what_it_gives_alone(rendered_flight):
    """`evaluate_side_by_side` hands every frame to each variant: each report as if run alone.

    So the benchmark's ratios compare the same frames and the same results, only timed under
    the same conditions; a paced variant (background re-anchoring) is refused beside others.
    """
    from feature_localizer.core.tracking import TrackingConfig
    from feature_localizer.evaluation.run import (
        evaluate,
        evaluate_side_by_side,
        EvaluationInputs,
        Variant,
    )

    inputs = EvaluationInputs.of(load_dataset(rendered_flight('hover_rotate', 12.0)))
    variants = (Variant('frame'), Variant('flight', tracking=None), Variant('flight'))
    together = evaluate_side_by_side(inputs, 'ORB', variants, every=4)
    for variant, report in zip(variants, together, strict=True):
        alone = evaluate(inputs, 'ORB', every=4, mode=variant.mode, tracking=variant.tracking)
        assert report.mode == alone.mode and len(report.frames) == len(alone.frames) == 61

        def outcome(frame):
            return (frame.index, frame.localized, frame.mode, frame.inliers,
                    frame.position_error_rel_height, frame.check)
        assert [outcome(f) for f in report.frames] == [outcome(f) for f in alone.frames]
        assert report.flight_counts == alone.flight_counts
    assert [f.mode for f in together[2].frames].count('track') > 30
    assert {f.mode for f in together[1].frames} <= {'prior', 'global', 'lost'}
    with pytest.raises(ValueError, match='paced'):
        evaluate_side_by_side(inputs, 'ORB', (Variant('frame'), Variant(
            'flight', tracking=TrackingConfig(background=True))))
    with pytest.raises(ValueError, match='mode'):
        Variant('sometimes')


def test_a_shaking_flight_reports_how_much_its_prior_was_widened(rendered_flight, tmp_path):
    """Each flight-mode frame's CSV row says how much the prior's σ were widened.

    The flight line sums it up. The same path with a multirotor's jitter on top widens more.
    The line also gives each of flight mode's counters that counted, as the JSON has them.

    (Shortened to 4 s, survey_30hz flies its lawn-mower eight times as fast: not smooth.)
    """
    import csv

    command = shutil.which('feature-localizer')
    widening = {}
    for scenario in ('survey_30hz_shaky', 'survey_30hz'):
        out = tmp_path / f'{scenario}.csv'
        document = tmp_path / f'{scenario}.json'
        run = subprocess.run([command, 'evaluate', str(rendered_flight(scenario, 4.0)),
                              '--algorithm', 'ORB', '--mode', 'flight', '--csv', str(out),
                              '--json', str(document)],
                             capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stderr
        summary = json.loads(document.read_text())
        line = next(text for text in run.stdout.splitlines() if 'frames by mode' in text)
        for counter in FLIGHT_COUNTERS:
            count = summary[counter.key]
            assert (f'; {counter.label} {count}' in line) == (count > 0), (counter, line)
        assert summary['anchors_fused'] > 0  # a re-anchor on a track: one counter that counts
        with out.open() as stream:
            rows = [row for row in csv.DictReader(stream) if row['prior_source']]
        assert len(rows) > 100  # every frame after the first fix has a prior
        widening[scenario] = np.array([[float(row[f'prior_widening_{axis}'])
                                        for axis in ('xy', 'z', 'yaw', 'tilt')]
                                       for row in rows])
        assert widening[scenario].min() >= 1.0
        assert ('prior σ widened' in run.stdout) == (widening[scenario].max() >= 1.05)
    shaky, fast = (np.median(widening[s], axis=0) for s in ('survey_30hz_shaky', 'survey_30hz'))
    # yaw and tilt: the jitter's. The tilt's barely: its blurred frames are fixes (with the
    # blur check at 2.0, 21 of the 121 failed it, and the prior, predicting across their
    # gaps, widened the tilt's σ by 1.34 in median; at 2.4, 2 failed, 1.02)
    assert shaky[2] > 1.2 and np.all(shaky[2:] > fast[2:]) and np.all(fast[2:] == 1.0)
    assert shaky[0] > fast[0]
