"""The core (and the error hierarchy it uses) runs without ROS: no rclpy, no message packages."""

import ast
from pathlib import Path
import subprocess
import sys

PACKAGE = Path(__file__).resolve().parents[1] / 'feature_localizer'
# numba compiles the SURF kernels; nothing else outside the standard library
ALLOWED_THIRD_PARTY = {'numpy', 'cv2', 'yaml', 'numba'}


def core_modules() -> list[Path]:
    return sorted((PACKAGE / 'core').rglob('*.py')) + [PACKAGE / 'errors.py']


def imported_top_level_names(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
    return names


def test_core_sources_import_only_the_standard_library_numpy_opencv_yaml_and_numba():
    offenders = {}
    for path in core_modules():
        foreign = {name for name in imported_top_level_names(path)
                   if name not in sys.stdlib_module_names
                   and name not in ALLOWED_THIRD_PARTY and name != 'feature_localizer'}
        if foreign:
            offenders[path.name] = sorted(foreign)
    assert len(core_modules()) > 3
    assert offenders == {}


def test_importing_every_core_module_loads_no_ros_module():
    modules = [f'feature_localizer.core.{p.stem}' for p in core_modules()
               if p.parent.name == 'core' and p.stem != '__init__']
    probe = (
        'import importlib, sys\n'
        f'for name in {modules!r}: importlib.import_module(name)\n'
        "ros = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'rosidl_runtime_py', 'rpyutils') or m.split('.')[0].endswith('_msgs'))\n"
        'print(len(sys.modules), ros)\n')
    result = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                            check=True)
    count, ros = result.stdout.strip().split(' ', 1)
    assert int(count) > 50  # the probe really imported the modules
    assert ros == '[]'
