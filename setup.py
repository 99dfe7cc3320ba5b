"""The Python package feature_localizer, declared once: modules, commands, data files.

Two builds follow this file. ``pip install .`` installs the ROS-free toolkit (``core``, ``io``,
``sim``, ``evaluation`` and the ``feature-localizer`` command) into any Python 3.11; the node
executables are installed too and say that they need ROS 2. The colcon build
(``CMakeLists.txt``) generates the messages with rosidl and then has setuptools install this
same declaration into the install space, beside the generated ``feature_localizer.msg``.
"""

from glob import glob
from pathlib import Path
import xml.etree.ElementTree as ElementTree

from setuptools import find_packages, setup

PACKAGE = 'feature_localizer'
HERE = Path(__file__).resolve().parent
#: The node executables: ``ros2 run feature_localizer NODE`` (each is module
#: ``feature_localizer.nodes.NODE``).
NODES = ('bag_replay_node', 'image_undistort_node', 'picture_align_node',
         'extractor_descriptor_evaluator_node', 'position_rotation_transform_node',
         'camera_visualisation_node', 'mavlink_bridge_node', 'node_container')
SHARE = f'share/{PACKAGE}'


def manifest_version() -> str:
    """Return the version in package.xml, the one ROS tools read."""
    version = ElementTree.parse(HERE / 'package.xml').findtext('version')
    if not version:
        raise SystemExit('package.xml: no <version>')
    return version.strip()


def requirements() -> list[str]:
    """Return the runtime requirements: requirements/python.txt without its comments."""
    lines = (HERE / 'requirements' / 'python.txt').read_text(encoding='utf-8').splitlines()
    return [line.split('#')[0].strip() for line in lines if line.split('#')[0].strip()]


def files(pattern: str) -> list[str]:
    """Return the files matching ``pattern`` (relative to this folder), sorted."""
    return sorted(glob(pattern, root_dir=HERE))


setup(
    name=PACKAGE,
    version=manifest_version(),
    description='Map-based localization of micro air vehicles: match a downward camera against '
                'a map image, recover the metric pose, compare it with motion capture.',
    long_description=(HERE / 'README.md').read_text(encoding='utf-8'),
    long_description_content_type='text/markdown',
    license='BSD-3-Clause',
    python_requires='>=3.11',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*']),
    install_requires=requirements(),
    entry_points={'console_scripts': [
        f'{PACKAGE.replace("_", "-")} = {PACKAGE}.cli.main:main',
        *(f'{node} = {PACKAGE}.nodes.executables:{node}' for node in NODES),
    ]},
    # Where ROS looks for them (share/feature_localizer/...); what the toolkit reads at run time
    # (the message definitions, the scenario manifests, the configuration), not the datasets.
    data_files=[
        (SHARE, ['package.xml']),
        (f'{SHARE}/msg', files('msg/*.msg')),
        (f'{SHARE}/config', files('config/*.yaml')),
        (f'{SHARE}/launch', files('launch/*.py')),
        (f'{SHARE}/bags', [*files('bags/*.yaml'), 'bags/README.md']),
    ],
    zip_safe=False,
)
