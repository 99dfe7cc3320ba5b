"""The package builds and tests like any ROS 2 package: colcon in a workspace, sources in src/."""

import os
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

from conftest import copy_checkout
from conftest import NODE_EXECUTABLES as NODES
import pytest

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """A workspace with the package in src/, built by colcon with its tests."""
    ws = tmp_path_factory.mktemp('ws')
    copy_checkout(ws / 'src' / 'feature_localizer')
    venv = Path(sys.prefix)
    env = dict(os.environ, AMENT_PREFIX_PATH=str(venv), CMAKE_PREFIX_PATH=str(venv))
    for variable in ('PYTHONPATH', 'COLCON_PREFIX_PATH'):
        env.pop(variable, None)
    build = subprocess.run(
        [str(venv / 'bin' / 'colcon'), 'build', '--event-handlers', 'console_direct-',
         '--cmake-args', f'-DPython3_EXECUTABLE={sys.executable}'],
        cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    assert 'stderr output' not in build.stdout, build.stdout[-3000:]
    return ws, env


def test_colcon_build_installs_setup_py_declaration_beside_the_messages(workspace):
    ws, env = workspace
    prefix = ws / 'install' / 'feature_localizer'
    for node in (*NODES, 'feature-localizer'):
        executable = prefix / 'lib' / 'feature_localizer' / node
        assert executable.is_file() and os.access(executable, os.X_OK), node
    share = prefix / 'share' / 'feature_localizer'
    for installed in ('package.xml', 'config/mocap.yaml', 'msg/DecomposedHomography.msg',
                      'launch/position_rotation_transform.launch.py', 'bags/survey.yaml'):
        assert (share / installed).is_file(), installed
    # no generated launcher, no hand-written install rule: the modules come from setup.py
    assert not list((ws / 'src' / 'feature_localizer' / 'cmake').glob('python_executable*'))
    version = ElementTree.parse(REPO / 'package.xml').findtext('version')
    probe = ('from feature_localizer.msg import DecomposedHomography\n'
             'from rclpy.serialization import serialize_message\n'
             'import feature_localizer, feature_localizer.core.mocap_transform as m\n'
             'serialize_message(DecomposedHomography())\n'
             'import feature_localizer.msg as msg\n'
             'print(msg.__file__, m.__file__, feature_localizer.__version__)\n')
    run = subprocess.run(
        ['bash', '-c', f'source {ws}/install/setup.bash && cd / && '
                       f"{sys.executable} -c '{probe}' && feature-localizer --version"],
        env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    package_file, core_file, installed_version, *command_version = run.stdout.split()
    assert package_file.startswith(str(prefix)) and core_file.startswith(str(prefix))
    assert installed_version == version and command_version == ['feature-localizer', version]


def test_colcon_test_runs_the_suite_against_the_install_space(workspace):
    ws, env = workspace
    # the suite, narrowed to two of its files: the generated messages over DDS, and the core
    selection = dict(env, PYTEST_ADDOPTS='-q -k "decomposed_homography_msg or rigid_transform"')
    run = subprocess.run(
        ['bash', '-c', f'source {ws}/install/setup.bash && colcon test '
                       '--event-handlers console_direct- && colcon test-result --all'],
        cwd=ws, env=selection, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    summary = run.stdout.strip().splitlines()[-1]  # "Summary: N tests, 0 errors, 0 failures, …"
    tests = int(summary.split()[1])
    assert tests > 20 and '0 errors, 0 failures' in summary, summary
