"""Tools no one here wrote read what we write: evo our trajectories, rosbags-convert our bags."""

from __future__ import annotations

import json
from pathlib import Path
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

from feature_localizer.io.bag_reader import BagReader
from feature_localizer.io.image_messages import image_to_array

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def hover(rendered_flight) -> Path:
    """2 s of hover_rotate as an MCAP dataset folder."""
    return rendered_flight('hover_rotate', 2.0)


def command(name: str) -> str:
    found = shutil.which(name)
    assert found is not None, f'{name} is not installed (requirements/test.txt)'
    return found


def test_evo_ape_on_the_exported_trajectories_gives_our_position_rmse(hover, tmp_path):
    tum, report = tmp_path / 'tum', tmp_path / 'e.json'
    run = subprocess.run([command('feature-localizer'), 'evaluate', str(hover), '--algorithm',
                          'SIFT', 'ORB', '--every', '2', '--json', str(report), '--tum',
                          str(tum)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    for ours in json.loads(report.read_text()):
        assert ours['localized'] > 15
        results = tmp_path / f"{ours['algorithm']}.zip"
        ape = subprocess.run([command('evo_ape'), 'tum', str(tum / 'ground_truth.tum'),
                              str(tum / f"{ours['algorithm']}.tum"), '--save_results',
                              str(results), '--no_warnings'],
                             capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert ape.returncode == 0, ape.stdout + ape.stderr
        stats = json.loads(zipfile.ZipFile(results).read('stats.json'))
        assert abs(stats['rmse'] - ours['position_rmse_m']) < 1e-6, (stats, ours)


def test_rosbags_convert_turns_our_mcap_bag_into_ros1_that_we_read_frame_exact(hover, tmp_path):
    ros1 = tmp_path / 'hover.bag'
    run = subprocess.run([command('rosbags-convert'), '--src', str(hover / 'bag'), '--dst',
                          str(ros1)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr

    def contents(path: Path) -> tuple[dict[str, int], list[tuple[int, int, np.ndarray]]]:
        with BagReader(path) as bag:
            counts = {topic: info.count for topic, info in bag.topics.items()}
            frames = [(item.timestamp_ns, item.message.header.stamp.sec * 10**9
                       + item.message.header.stamp.nanosec, image_to_array(item.message))
                      for item in bag.messages(['/cam0/image_raw'])]
        return counts, frames

    (counts, frames), (counts_ros1, frames_ros1) = contents(hover / 'bag'), contents(ros1)
    assert counts_ros1 == counts and len(frames) == 41
    for (bag_ns, stamp_ns, pixels), (bag_ns1, stamp_ns1, pixels1) in zip(
            frames, frames_ros1, strict=True):
        assert (bag_ns1, stamp_ns1) == (bag_ns, stamp_ns)
        assert pixels1.dtype == pixels.dtype and np.array_equal(pixels1, pixels)
