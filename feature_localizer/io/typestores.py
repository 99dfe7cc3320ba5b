"""The message type stores bags are written with: ROS 2 Jazzy for ROS 2 bags, Noetic for ROS 1.

Both know the package's own ``feature_localizer/msg/DecomposedHomography`` (read from the
``msg/`` folder of the source tree or of an install space), so bags recorded from the node
graph can be written and read like any other.
"""

from __future__ import annotations

from functools import cache
import os
from pathlib import Path

from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from rosbags.typesys.store import Typestore

PACKAGE_MESSAGES = ('DecomposedHomography',)


@cache
def ros2_typestore() -> Typestore:
    """Jazzy's standard messages plus the package's own."""
    return _with_package_messages(get_typestore(Stores.ROS2_JAZZY))


@cache
def ros1_typestore() -> Typestore:
    """Noetic's standard messages plus the package's own."""
    return _with_package_messages(get_typestore(Stores.ROS1_NOETIC))


def _with_package_messages(store: Typestore) -> Typestore:
    for name in PACKAGE_MESSAGES:
        definition = _message_file(f'{name}.msg')
        if definition is not None:
            store.register(get_types_from_msg(definition.read_text(),
                                              f'feature_localizer/msg/{name}'))
    return store


def _message_file(name: str) -> Path | None:
    """Find ``msg/NAME`` beside the sources, else in an install space on AMENT_PREFIX_PATH."""
    candidates = [Path(__file__).resolve().parents[2] / 'msg' / name]
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / 'share' / 'feature_localizer' / 'msg' / name)
    return next((path for path in candidates if path.is_file()), None)
