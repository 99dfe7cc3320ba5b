"""The package builds like any ROS 2 package: colcon in a workspace, sources under src/."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

REPO = Path(__file__).resolve().parents[1]
PACKAGE_CONTENT = ['package.xml', 'CMakeLists.txt', 'cmake', 'msg', 'feature_localizer', 'config',
                   'launch']
#: What git holds of bags/: the manifests and the README (datasets generated there are ignored).
BAGS_CONTENT = ['README.md', 'hover_rotate.yaml', 'z_sweep.yaml', 'survey.yaml']


def test_colcon_build_in_a_workspace_installs_message_executables_and_share(tmp_path):
    source = tmp_path / 'ws' / 'src' / 'feature_localizer'
    source.mkdir(parents=True)
    for name in PACKAGE_CONTENT:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, source / name, ignore=shutil.ignore_patterns('__pycache__'))
        else:
            shutil.copy2(src, source / name)
    (source / 'bags').mkdir()
    for name in BAGS_CONTENT:
        shutil.copy2(REPO / 'bags' / name, source / 'bags' / name)
    venv = Path(sys.prefix)
    env = dict(os.environ, AMENT_PREFIX_PATH=str(venv), CMAKE_PREFIX_PATH=str(venv))
    for variable in ('PYTHONPATH', 'COLCON_PREFIX_PATH'):
        env.pop(variable, None)
    build = subprocess.run(
        [str(venv / 'bin' / 'colcon'), 'build', '--event-handlers', 'console_direct-',
         '--cmake-args', f'-DPython3_EXECUTABLE={sys.executable}', '-DBUILD_TESTING=OFF'],
        cwd=tmp_path / 'ws', env=env, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]

    prefix = tmp_path / 'ws' / 'install' / 'feature_localizer'
    executable = prefix / 'lib' / 'feature_localizer' / 'position_rotation_transform_node'
    assert executable.is_file() and os.access(executable, os.X_OK)
    share = prefix / 'share' / 'feature_localizer'
    for installed in ('package.xml', 'config/mocap.yaml', 'msg/DecomposedHomography.msg',
                      'launch/position_rotation_transform.launch.py', 'bags/survey.yaml'):
        assert (share / installed).is_file(), installed

    probe = ('from feature_localizer.msg import DecomposedHomography\n'
             'from rclpy.serialization import serialize_message\n'
             'import feature_localizer.core.mocap_transform as m\n'
             'serialize_message(DecomposedHomography())\n'
             'import feature_localizer.msg as msg\n'
             'print(msg.__file__)\n'
             'print(m.__file__)\n')
    run = subprocess.run(
        ['bash', '-c', f'source {tmp_path}/ws/install/setup.bash && cd / && '
                       f"{sys.executable} -c '{probe}'"],
        env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    package_file, core_file = run.stdout.split()
    assert package_file.startswith(str(prefix)) and core_file.startswith(str(prefix))
