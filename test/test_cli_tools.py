"""The installed `feature-localizer` command: features, match and mpp on real images."""

import json
from pathlib import Path
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from feature_localizer.core.footprint import apply_homography, frame_corners
from feature_localizer.sample_data import sample_path


def feature_localizer(*args):
    command = shutil.which('feature-localizer')
    assert command is not None, 'feature-localizer is not on PATH'
    return subprocess.run([command, *map(str, args)], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope='module')
def graffiti():
    storage = cv2.FileStorage(str(sample_path('H1to3p.xml')), cv2.FILE_STORAGE_READ)
    H = storage.getNode('H13').mat()
    storage.release()
    return sample_path('graf1.png'), sample_path('graf3.png'), H


def test_features_reports_and_writes_every_keypoint(tmp_path, graffiti):
    out, drawing = tmp_path / 'kp.json', tmp_path / 'kp.png'
    run = feature_localizer('features', graffiti[0], '--algorithm', 'ORB', '--param',
                            'max_features=500', '--json', out, '--draw', drawing)
    assert run.returncode == 0, run.stderr
    document = json.loads(out.read_text())
    assert document['algorithm'] == 'ORB' and document['params']['max_features'] == 500
    assert 0 < document['count'] <= 500 and document['count'] == len(document['keypoints'])
    assert f"ORB: {document['count']} keypoints" in run.stdout
    first = document['keypoints'][0]
    assert set(first) == {'x', 'y', 'size', 'angle', 'response'}
    assert 0 <= first['x'] < document['width'] and 0 <= first['y'] < document['height']
    assert cv2.imread(str(drawing)).shape[:2] == (document['height'], document['width'])


def test_match_recovers_the_graffiti_homography_and_draws_it(tmp_path, graffiti):
    image1, image3, H_true = graffiti
    out, drawing = tmp_path / 'match.json', tmp_path / 'match.png'
    run = feature_localizer('match', image1, image3, '--algorithm', 'SIFT', '--json', out,
                            '--draw', drawing)
    assert run.returncode == 0, run.stderr
    document = json.loads(out.read_text())
    assert document['matches_ratio'] >= document['inliers'] >= 100
    assert document['inlier_ratio'] == pytest.approx(
        document['inliers'] / document['matches_ratio'])
    corners = frame_corners(800, 640)
    error = np.linalg.norm(apply_homography(np.array(document['H']), corners)
                           - apply_homography(H_true, corners), axis=1)
    assert error.mean() < 5.0
    assert 'H (A -> B):' in run.stdout and 'inliers' in run.stdout
    assert cv2.imread(str(drawing)).shape[:2] == (640, 1600)


def test_match_without_a_homography_exits_1_with_the_reason(tmp_path):
    flat = tmp_path / 'flat.png'
    cv2.imwrite(str(flat), np.full((200, 300), 90, np.uint8))
    out = tmp_path / 'match.json'
    run = feature_localizer('match', flat, flat, '--json', out)
    assert run.returncode == 1
    document = json.loads(out.read_text())
    assert document['H'] is None and 'too few matches' in document['failure']


@pytest.mark.parametrize(('args', 'message'), [
    (['features', 'missing.png'], 'missing.png: no such file'),
    (['features', '{image}', '--algorithm', 'FOO'], "unknown feature algorithm 'FOO'; known:"),
    (['features', '{image}', '--algorithm', 'ORB', '--param', 'n_levels=0'], 'n_levels must'),
    (['features', '{image}', '--param', 'oops'], '--param takes NAME=VALUE'),
    (['mpp', '--focal', '373'], '--focal needs --resolution'),
])
def test_bad_input_is_one_clear_line_and_exit_status_2(args, message, graffiti):
    run = feature_localizer(*[a.format(image=graffiti[0]) for a in args])
    assert run.returncode == 2
    assert message in run.stderr and 'Traceback' not in run.stderr
    assert run.stderr.startswith(f'feature-localizer {args[0]}: error:')


def test_mpp_prints_the_thesis_height_for_hirise_and_plots_fig_5_4(tmp_path):
    plot = tmp_path / 'mpp.png'
    run = feature_localizer('mpp', '--focal', '373', '--resolution', '752', '--plot', plot)
    assert run.returncode == 0, run.stderr
    assert '0.3 m/px is reached at 111.9 m' in run.stdout
    assert 'MPP = 0.00268 · h' in run.stdout
    image = cv2.imread(str(plot))
    assert image is not None and image.shape[1] > 500 and image.std() > 10


def test_mpp_takes_the_camera_from_a_camchain():
    camchain = Path(__file__).resolve().parents[1] / 'config' / 'camchain.yaml'
    run = feature_localizer('mpp', '--camchain', camchain, '--heights', '10')
    assert run.returncode == 0, run.stderr
    assert f'{10 / 458.654:.5f}' in run.stdout


@pytest.mark.parametrize('command', ['evaluate', 'bench', 'experiment'])
def test_algorithm_takes_several_names_at_once_or_repeated(command):
    from feature_localizer.cli.common import chosen_algorithms
    from feature_localizer.cli.main import build_parser

    head = [command, 'scale'] if command == 'experiment' else [command, 'DATASET']
    parser = build_parser()
    listed = parser.parse_args([*head, '--algorithm', 'SIFT', 'ORB', 'AKAZE'])
    repeated = parser.parse_args([*head, '--algorithm', 'SIFT', '--algorithm', 'ORB',
                                  '--algorithm', 'AKAZE', '--algorithm', 'SIFT'])
    assert listed.algorithm == ['SIFT', 'ORB', 'AKAZE']
    assert chosen_algorithms(repeated.algorithm, ['BRISK']) == ['SIFT', 'ORB', 'AKAZE']
    assert chosen_algorithms(parser.parse_args(head).algorithm, ['BRISK']) == ['BRISK']
