"""``pip install`` of the built wheel gives the ROS-free toolkit in a Python without ROS.

The wheel is built from the checkout offline (no build isolation) and installed into a bare
virtual environment, which sees only the distributions the wheel requires (and theirs), linked
from this environment: not rclpy, not the messages. There ``synth`` renders a flight and
``evaluate`` localizes it; the ROS parts say that they need ROS 2.
"""

from __future__ import annotations

from importlib.metadata import Distribution, distribution
import json
import os
from pathlib import Path
import subprocess
import sys
import zipfile

from conftest import copy_checkout
from conftest import NODE_EXECUTABLES as NODES
from packaging.requirements import Requirement
import pytest

from feature_localizer.evaluation.dataset_evaluation import evaluate_dataset

pytestmark = pytest.mark.slow



def requirement_closure(requirements: list[str]) -> dict[str, Distribution]:
    """The installed distributions that ``requirements`` need, theirs included."""
    found: dict[str, Distribution] = {}
    pending = list(requirements)
    while pending:
        requirement = Requirement(pending.pop())
        if requirement.marker and not requirement.marker.evaluate({'extra': ''}):
            continue
        dist = distribution(requirement.name)
        key = dist.metadata['Name'].lower().replace('_', '-')
        if key not in found:
            found[key] = dist
            pending += dist.requires or []
    return found


def link_distributions(dists: dict[str, Distribution], folder: Path) -> None:
    """Symlink each distribution's top-level modules and metadata into ``folder``."""
    folder.mkdir()
    for dist in dists.values():
        root = Path(dist.locate_file(''))
        for top in {Path(f).parts[0] for f in dist.files or [] if not str(f).startswith('..')}:
            if not (folder / top).exists() and (root / top).exists():
                (folder / top).symlink_to(root / top)


@pytest.fixture(scope='module')
def built_wheel(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp('wheel')
    source = copy_checkout(work / 'checkout')
    run = subprocess.run([sys.executable, '-m', 'pip', 'wheel', '--no-deps', '--no-index',
                          '--no-build-isolation', '--wheel-dir', str(work / 'dist'),
                          str(source)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    (wheel,) = (work / 'dist').glob('feature_localizer-*.whl')
    return wheel


@pytest.fixture(scope='module')
def bare_venv(built_wheel, tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp('venv')
    venv = work / 'venv'
    # with pip of its own: the toolkit fetches its sample imagery with it on first use
    created = in_venv(venv, sys.executable, '-m', 'venv', venv, timeout=300)
    assert created.returncode == 0, created.stderr
    with zipfile.ZipFile(built_wheel) as wheel:
        metadata = wheel.read(next(n for n in wheel.namelist()
                                   if n.endswith('.dist-info/METADATA'))).decode()
    requires = [line.split(':', 1)[1].strip() for line in metadata.splitlines()
                if line.startswith('Requires-Dist:')]
    assert {'numpy', 'rosbags', 'opencv-contrib-python-headless'} <= {
        Requirement(r).name for r in requires}
    link_distributions(requirement_closure(requires), work / 'dependencies')
    site = next((venv / 'lib').glob('python3*/site-packages'))
    (site / 'dependencies.pth').write_text(f"{work / 'dependencies'}\n")
    install = in_venv(venv, 'python', '-m', 'pip', 'install', '--no-deps', '--no-index',
                      '--disable-pip-version-check', built_wheel, timeout=300)
    assert install.returncode == 0, install.stdout[-2000:] + install.stderr[-2000:]
    return venv


def without_timings(document: dict) -> dict:
    """A report's JSON document without what the clock measured."""
    frames = [{k: v for k, v in f.items() if k not in ('ms', 'stage_ms')}
              for f in document['per_frame']]
    return {**{k: v for k, v in document.items() if k != 'median_ms'}, 'per_frame': frames}


def in_venv(venv: Path, *command: str | Path, timeout: float = 600):
    """Run ``command`` as in a shell where only ``venv`` is active: no ROS, no install space."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'LD_LIBRARY_PATH', 'VIRTUAL_ENV',
                        'CMAKE_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'PYTHONHOME')
           and not k.startswith(('ROS_', 'RMW_', '_ROS_'))}
    env['PATH'] = f"{venv / 'bin'}{os.pathsep}/usr/bin:/bin"
    return subprocess.run([str(c) for c in command], env=env, cwd=venv.parent,
                          capture_output=True, text=True, timeout=timeout)


def test_the_wheel_holds_the_package_its_data_and_nothing_else(built_wheel):
    names = zipfile.ZipFile(built_wheel).namelist()
    data = sorted(n.split('.data/data/', 1)[1] for n in names if '.data/data/' in n)
    assert data == sorted(
        ['share/feature_localizer/package.xml', 'share/feature_localizer/bags/README.md']
        + [f'share/feature_localizer/{p}' for p in (
            'msg/DecomposedHomography.msg', 'msg/FrameStatistics.msg', 'msg/FrameTiming.msg',
            'msg/LocalizationError.msg')]
        + [f'share/feature_localizer/bags/{p.name}'
           for p in (Path(__file__).parents[1] / 'bags').glob('*.yaml')]
        + [f'share/feature_localizer/config/{p.name}'
           for p in (Path(__file__).parents[1] / 'config').glob('*.yaml')]
        + [f'share/feature_localizer/launch/{p.name}'
           for p in (Path(__file__).parents[1] / 'launch').glob('*.py')])
    code = [n for n in names if '.dist-info/' not in n and '.data/' not in n]
    assert code and all(n.startswith('feature_localizer/') and n.endswith('.py') for n in code)
    assert 'feature_localizer/core/localizer.py' in code
    assert not any(part in n for n in names for part in ('__pycache__', 'test/', 'msg/_'))
    entry_points = zipfile.ZipFile(built_wheel).read(
        next(n for n in names if n.endswith('entry_points.txt'))).decode()
    for command in ('feature-localizer', *NODES):
        assert f'{command} = ' in entry_points, command


def test_synth_and_evaluate_run_from_the_wheel_without_ros(bare_venv):
    probe = in_venv(bare_venv, 'python', '-c', 'import rclpy')
    assert probe.returncode != 0 and "No module named 'rclpy'" in probe.stderr
    dataset = bare_venv.parent / 'sweep'
    synth = in_venv(bare_venv, 'feature-localizer', 'synth', 'z_sweep', '--duration', '2',
                    '--out', dataset)
    assert synth.returncode == 0, synth.stderr
    evaluate = in_venv(bare_venv, 'feature-localizer', 'evaluate', dataset, '--algorithm',
                       'ORB', 'SIFT', '--every', '4', '--json', bare_venv.parent / 'e.json')
    assert evaluate.returncode == 0, evaluate.stderr
    reports = json.loads((bare_venv.parent / 'e.json').read_text())
    assert [r['algorithm'] for r in reports] == ['ORB', 'SIFT']
    # 41 frames, every 4th; the sweep climbs to 4× the map's scale, where ORB's poses fail the
    # integrity checks (with a reason) and SIFT's still pass
    assert all(r['frames'] == 11 and r['false_fixes'] == 0 for r in reports), reports
    assert reports[0]['localized'] >= 4 and reports[1]['localized'] >= 9, reports
    assert all(f['check'] for r in reports for f in r['per_frame'] if not f['localized'])
    # the same numbers as the toolkit of this checkout gives on the same dataset
    here = evaluate_dataset(dataset, ['ORB', 'SIFT'], every=4).reports
    assert [without_timings(r) for r in reports] == [
        without_timings(json.loads(json.dumps(r.document()))) for r in here]


def test_the_ros_parts_say_they_need_ros_2(bare_venv, tmp_path):
    node = in_venv(bare_venv, 'bag_replay_node', '--ros-args', '-p', 'bag:=x', timeout=60)
    assert node.returncode == 1
    assert 'bag_replay_node needs ROS 2' in node.stderr and 'Traceback' not in node.stderr
    launch = in_venv(bare_venv, 'feature-localizer', 'launch', 'evaluator', '--dataset',
                     tmp_path, timeout=60)
    assert launch.returncode == 2 and 'launch needs ROS 2' in launch.stderr

