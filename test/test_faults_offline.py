"""Bad input and damaged data on the command line: counted skips, right blame, no lost frames.

Every test here is one row of the fault table in docs/reliability.md: it feeds the installed
``feature-localizer`` a dataset or an option that is broken in one known way and checks what
the program does (a clear line and exit status 2, or a warning and results from what is
usable), and that no traceback reaches the user.
"""

from __future__ import annotations

import json
from pathlib import Path
import shutil
import subprocess

import cv2
import numpy as np
import pytest
import yaml

from feature_localizer.io.bag_reader import BagReader
from feature_localizer.io.bag_writer import BagWriter
from feature_localizer.io.dataset import load_dataset
from feature_localizer.sim.flight_writer import write_flight
from feature_localizer.sim.scenario import load_scenario

FRAMES = 41  # 2 s of hover_rotate at 20 Hz


def feature_localizer(*args, timeout=300):
    command = shutil.which('feature-localizer')
    assert command is not None, 'feature-localizer is not on PATH'
    return subprocess.run([command, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def refused(run, *phrases):
    """The run ended with one clear error line (exit 2), no traceback, no results."""
    assert run.returncode == 2, (run.stdout, run.stderr)
    assert 'Traceback' not in run.stderr, run.stderr
    assert '| algorithm |' not in run.stdout  # refused before any work
    error = [line for line in run.stderr.splitlines() if 'error:' in line]
    assert len(error) == 1, run.stderr
    for phrase in phrases:
        assert phrase in error[0], error[0]
    return error[0]


@pytest.fixture(scope='module')
def hover(rendered_flight) -> Path:
    """2 s of hover_rotate (41 frames, MCAP)."""
    return rendered_flight('hover_rotate', 2.0)


def copy_dataset(source: Path, target: Path) -> Path:
    shutil.copytree(source, target, ignore=shutil.ignore_patterns('bag', 'bag.bag'))
    return target


def rewritten(source: Path, target: Path, edit) -> Path:
    """A copy of ``source`` whose bag is rewritten message by message through ``edit``.

    ``edit(topic, index_on_topic, message)`` returns the message to write, or None to drop it.
    """
    copy_dataset(source, target)
    counts: dict[str, int] = {}
    with BagReader(source / 'bag') as bag, BagWriter(target / 'bag') as out:
        for item in bag.messages():
            index = counts[item.topic] = counts.get(item.topic, -1) + 1
            message = edit(item.topic, index, item.message)
            if message is not None:
                out.write(item.topic, item.timestamp_ns, message)
    return target


def evaluated(dataset: Path, tmp_path: Path, *extra):
    out = tmp_path / 'e.json'
    run = feature_localizer('evaluate', dataset, '--algorithm', 'ORB', '--json', out, *extra)
    assert run.returncode == 0, run.stderr
    assert 'Traceback' not in run.stderr
    return run, json.loads(out.read_text())


# --- broken data inside a bag --------------------------------------------------------------

@pytest.mark.slow
def test_broken_mocap_samples_are_left_out_and_counted_not_fatal(hover, tmp_path):
    """Before: one zero quaternion aborted the whole evaluation with a ValueError."""
    def edit(topic, index, msg):
        if topic == '/vicon/mav/pose' and index == 30:
            msg.pose.orientation.x = msg.pose.orientation.y = 0.0
            msg.pose.orientation.z = msg.pose.orientation.w = 0.0
        if topic == '/vicon/mav/pose' and index == 90:
            msg.pose.position.z = float('nan')
        return msg

    run, document = evaluated(rewritten(hover, tmp_path / 'broken', edit), tmp_path)
    assert 'warning: 2 broken mocap sample(s) left out of the ground truth' in run.stderr
    assert document['frames'] == FRAMES and document['success_rate'] == 1.0
    assert document['frames_with_ground_truth'] == FRAMES
    assert document['position_rmse_rel_height'] < 0.01


@pytest.mark.slow
def test_undecodable_frames_are_counted_failures_and_the_rest_is_evaluated(hover, tmp_path):
    """Before: one frame that did not decode ended the run with no results."""
    def edit(topic, index, msg):
        if topic == '/cam0/image_raw' and index in (3, 17):
            msg.data = msg.data[:100]  # cut short
        elif topic == '/cam0/image_raw' and index == 25:
            msg.encoding = 'yuv-unknown'
        elif topic == '/cam0/image_raw' and index == 30:
            msg.width = msg.height = 0
        return msg

    run, document = evaluated(rewritten(hover, tmp_path / 'frames', edit), tmp_path)
    failed = [f for f in document['per_frame'] if not f['localized']]
    assert [f['index'] for f in failed] == [3, 17, 25, 30]
    assert all(f['failure'].startswith('undecodable frame: ') for f in failed)
    assert "unsupported image encoding 'yuv-unknown'" in failed[2]['failure']
    assert 'no pixels' in failed[3]['failure']
    assert document['undecodable_frames'] == 4 and document['localized'] == FRAMES - 4
    assert 'warning: 4 frame(s) did not decode' in run.stderr
    assert document['median_ms'] > 0  # the failed frames do not make the timing NaN


def cut(path: Path, keep: float) -> None:
    size = path.stat().st_size
    with path.open('r+b') as stream:
        stream.truncate(int(size * keep))


def overwrite(path: Path, at: float) -> None:
    with path.open('r+b') as stream:
        stream.seek(int(path.stat().st_size * at))
        stream.write(np.random.default_rng(5).integers(0, 256, 4096, np.uint8).tobytes())


@pytest.mark.parametrize(('bag_format', 'damage', 'frames_at_least'), [
    ('mcap', lambda p: cut(p, 0.99), 38),
    ('ros1', lambda p: cut(p, 0.99), 38),
    ('sqlite3', lambda p: cut(p, 0.999), 38),   # cut inside the last page
    ('sqlite3', lambda p: overwrite(p, 0.5), 15),
])
@pytest.mark.slow
def test_a_damaged_bag_is_evaluated_up_to_the_damage_which_is_named(hover, tmp_path,
                                                                   bag_format, damage,
                                                                   frames_at_least):
    """Before: exit 2 and no results (MCAP, ROS 1), or an apsw.CorruptError traceback."""
    dataset = tmp_path / bag_format
    write_flight(load_scenario('hover_rotate', duration_s=2.0), dataset, bag_format)
    storage = next(p for p in dataset.rglob('*') if p.suffix in ('.mcap', '.bag', '.db3'))
    damage(storage)
    run, document = evaluated(dataset, tmp_path)
    assert frames_at_least <= document['frames'] < FRAMES
    assert document['success_rate'] == 1.0
    assert document['bag_damage'].startswith(str(storage))
    assert 'warning:' in run.stderr and 'damage' in run.stderr and str(storage) in run.stderr


def test_a_16_bit_map_is_brought_to_8_bits_not_wrapped(hover, tmp_path):
    """Before: map.png of a 12-bit camera in 16-bit words was cast to uint8: 0 % localized."""
    dataset = tmp_path / 'deep'
    shutil.copytree(hover, dataset)
    image = cv2.imread(str(dataset / 'map.png'), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(dataset / 'map.png'), image.astype(np.uint16) * 16 + 7)
    assert cv2.imread(str(dataset / 'map.png'), cv2.IMREAD_UNCHANGED).dtype == np.uint16
    _, document = evaluated(dataset, tmp_path, '--every', '4')
    assert document['success_rate'] >= 0.9
    assert document['position_rmse_rel_height'] < 0.01


# --- the right file blamed ----------------------------------------------------------------

def edit_yaml(path: Path, change) -> None:
    document = yaml.safe_load(path.read_text())
    change(document)
    path.write_text(yaml.safe_dump(document))


def test_a_camchain_topic_missing_from_the_bag_blames_camchain_cam0(hover, tmp_path):
    """Before: evaluate and bench ended in a KeyError traceback; the graph ran and said nothing."""
    dataset = tmp_path / 'topic'
    shutil.copytree(hover, dataset)
    edit_yaml(dataset / 'camchain.yaml', lambda d: d['cam0'].update(rostopic='/cam9/image'))
    for command in ('evaluate', 'bench'):
        refused(feature_localizer(command, dataset, '--algorithm', 'ORB'),
                f"{dataset}/camchain.yaml: key 'cam0': rostopic /cam9/image is not in",
                'its image topics: /cam0/image_raw')


def test_a_mocap_topic_missing_from_the_bag_blames_mocap_yaml(hover, tmp_path):
    dataset = tmp_path / 'mocap'
    shutil.copytree(hover, dataset)
    edit_yaml(dataset / 'mocap.yaml', lambda d: d.update(topic='/optitrack/pose'))
    refused(feature_localizer('evaluate', dataset, '--algorithm', 'ORB'),
            f"{dataset}/mocap.yaml: key 'topic': /optitrack/pose is not in",
            'its pose topics: /vicon/mav/pose')


@pytest.mark.ros
@pytest.mark.parametrize('file, change, phrase', [
    ('camchain.yaml', lambda d: d['cam0'].update(rostopic='/cam9/image'),
     "key 'cam0': rostopic /cam9/image is not in"),
    ('mocap.yaml', lambda d: d.update(topic='/optitrack/pose'),
     "mocap.yaml: key 'topic': /optitrack/pose is not in")])
def test_launch_refuses_a_dataset_whose_topics_are_not_in_the_bag(hover, tmp_path, file, change,
                                                                   phrase):
    """Before: the graph ran, published nothing and exited 0."""
    dataset = tmp_path / 'topics'
    shutil.copytree(hover, dataset)
    edit_yaml(dataset / file, change)
    refused(feature_localizer('launch', 'evaluator', '--dataset', dataset), phrase)


@pytest.mark.slow
def test_a_bag_without_frames_is_refused_naming_its_topics(hover, tmp_path):
    dataset = rewritten(hover, tmp_path / 'noframes',
                        lambda t, i, m: None if t == '/cam0/image_raw' else m)
    refused(feature_localizer('evaluate', dataset),
            "camchain.yaml: key 'cam0'", 'its image topics: none')


@pytest.mark.parametrize('content', [b'', b'this is no bag at all'])
def test_an_empty_or_foreign_bag_file_blames_the_bag(hover, tmp_path, content):
    """Before: the message blamed mocap.yaml's topic."""
    dataset = copy_dataset(hover, tmp_path / 'junk')
    (dataset / 'bag.bag').write_bytes(content)
    error = refused(feature_localizer('evaluate', dataset), f'{dataset}/bag.bag: byte 0')
    assert 'mocap.yaml' not in error


def test_a_map_camera_below_the_ground_blames_map_pose_yaml(hover, tmp_path):
    """Before: the message blamed camchain.yaml: cam1."""
    dataset = tmp_path / 'below'
    shutil.copytree(hover, dataset)
    edit_yaml(dataset / 'map_pose.yaml', lambda d: d['position'].__setitem__(2, -1.0))
    refused(feature_localizer('evaluate', dataset),
            f"{dataset}/map_pose.yaml: key 'position': the map camera must be above")


def test_a_time_offset_that_misses_the_frames_is_warned_about(hover, tmp_path):
    """Before: '100 % localized', every error blank, no word about why."""
    dataset = tmp_path / 'offset'
    shutil.copytree(hover, dataset)
    edit_yaml(dataset / 'mocap.yaml', lambda d: d.update(time_offset_s=1000.0))
    run, document = evaluated(dataset, tmp_path, '--every', '8')
    assert document['frames_with_ground_truth'] == 0
    assert 'warning: ground truth covers 0 of 6 frame(s)' in run.stderr
    assert 'check mocap.yaml time_offset_s' in run.stderr


def test_a_camchain_that_is_not_utf8_is_named(tmp_path):
    """Before: a UnicodeDecodeError without the file's name."""
    camchain = tmp_path / 'camchain.yaml'
    content = b'cam0:\n  camera_model: pinhole\n  \xff\xfe broken\n'
    camchain.write_bytes(content)
    offset = content.index(bytes([0xff]))
    refused(feature_localizer('mpp', '--camchain', camchain),
            f'{camchain}: not UTF-8 text (byte {offset} is 0xff)')


# --- options checked before any work -------------------------------------------------------

def bad_options(hover: Path, tmp_path: Path) -> list[tuple[list[str], str]]:
    image = hover / 'map.png'
    return [
        (['evaluate', hover, '--json', '/nonexistent/e.json'], 'folder /nonexistent does not'),
        (['evaluate', hover, '--csv', '/proc/e.csv'], 'cannot write in /proc'),
        (['evaluate', hover, '--plots', hover / 'map.png'], 'is a file, not a folder'),
        (['evaluate', hover, '--tum', '/proc/tum'], 'cannot write in /proc'),
        (['evaluate', hover, '--every', '0'], 'must be ≥ 1'),
        (['bench', hover, '--every', 'x'], "expected an integer, got 'x'"),
        (['experiment', 'scale', '--json', '/nonexistent/x.json'], 'does not exist'),
        (['experiment', 'scale', '--plot', tmp_path / 'x.txt'], 'figures are saved as'),
        (['experiment', 'scale', '--trials', '0'], 'must be ≥ 1'),
        (['mpp', '--focal', '300', '--resolution', '640', '--plot', '/nonexistent/p.png'],
         'does not exist'),
        (['mpp', '--focal', 'inf', '--resolution', '640'], 'must be finite'),
        (['mpp', '--focal', '300', '--resolution', '640', '--heights', '10', '-1'],
         'must be > 0, got -1'),
        (['mpp', '--focal', '300', '--resolution', '640', '--orbital-mpp', '-1'],
         'must be > 0'),
        (['synth', 'hover_rotate', '--out', '/proc/flight'], 'cannot write in /proc'),
        (['extract', hover, '--index', '0', '--out', tmp_path / 'x.txt'],
         "no image format named '.txt'"),
        (['extract', hover, '--time', '1e300', '--out', tmp_path / 'f.png'],
         'is after the end of the bag'),
        (['extract', hover, '--time', 'nan', '--out', tmp_path / 'f.png'], 'must be finite'),
        (['features', image, '--draw', tmp_path / 'x.txt'], "no image format named '.txt'"),
        (['features', image, '--repeat', '0'], 'must be ≥ 1'),
        (['match', image, image, '--threshold', 'nan'], 'must be finite'),
        (['match', image, image, '--ratio', '2'], 'must be ≤ 1'),
        (['launch', 'evaluator', '--dataset', hover, '--linger', '-1'], 'must be ≥ 0'),
    ]


@pytest.mark.parametrize('case', range(22))
def test_a_bad_option_is_refused_at_once_with_one_line(hover, tmp_path, case):
    """Before: tracebacks, often after the whole run, or a meaningless value accepted."""
    options = bad_options(hover, tmp_path)
    assert len(options) == 22
    argv, phrase = options[case]
    refused(feature_localizer(*argv, timeout=60), phrase)


def test_tiny_images_have_no_features_instead_of_crashing_opencv(tmp_path):
    """Before: ORB and BRISK raised cv2.error on a 1×1 image."""
    tiny = tmp_path / 'tiny.png'
    cv2.imwrite(str(tiny), np.zeros((1, 1), np.uint8))
    for algorithm in ('ORB', 'BRISK', 'AKAZE'):
        run = feature_localizer('match', tiny, tiny, '--algorithm', algorithm)
        assert run.returncode == 1 and 'too few matches' in run.stdout, run.stderr
        assert 'Traceback' not in run.stderr


def test_output_into_a_closed_pipe_ends_quietly():
    """Before: ``feature-localizer … | head`` ended in a BrokenPipeError traceback."""
    command = [shutil.which('feature-localizer'), 'mpp', '--focal', '300', '--resolution',
               '640', '--heights', *[str(h) for h in range(1, 6001)]]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert process.stdout.readline().startswith(b'focal 300 px')
    process.stdout.close()  # as head does after its lines
    stderr = process.stderr.read().decode()
    assert process.wait(timeout=60) == 141, stderr
    assert 'Traceback' not in stderr and 'BrokenPipeError' not in stderr


def test_ctrl_c_ends_a_command_with_one_line(hover):
    """Before: a KeyboardInterrupt traceback."""
    import os
    import signal
    import time

    # as in a terminal: the test run may have been started with SIGINT ignored (a background
    # job of a script), and a child inherits that, so Python would never raise KeyboardInterrupt
    process = subprocess.Popen([shutil.which('feature-localizer'), 'evaluate', str(hover)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    bag = str(next((hover / 'bag').glob('*.mcap')))

    def reading_the_bag() -> bool:
        fds = Path(f'/proc/{process.pid}/fd')
        try:
            return any(os.readlink(fd) == bag for fd in fds.iterdir())
        except (FileNotFoundError, ProcessLookupError):
            return False

    deadline = time.monotonic() + 120
    while not reading_the_bag():
        assert time.monotonic() < deadline and process.poll() is None
        time.sleep(0.01)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130
    assert stderr.strip() == 'feature-localizer evaluate: interrupted'


def test_the_dataset_reports_what_it_left_out(hover):
    truth = load_dataset(hover).ground_truth()
    assert truth.broken == 0 and truth.damage is None and truth.warnings() == []
