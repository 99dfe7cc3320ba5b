"""The message type stores bags are written with: ROS 2 Jazzy for ROS 2 bags, Noetic for ROS 1.

Both know the package's own ``feature_localizer/msg/DecomposedHomography`` (read from the
package's ``msg/`` folder, `package_file`), so bags recorded from the node graph can be written
and read like any other.
"""

from __future__ import annotations

from functools import cache

from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from rosbags.typesys.store import Typestore

from feature_localizer.package_files import package_file

PACKAGE_MESSAGES = ('DecomposedHomography', 'FrameStatistics', 'FrameTiming', 'LocalizationError')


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
        definition = package_file(f'msg/{name}.msg').read_text(encoding='utf-8')
        store.register(get_types_from_msg(definition, f'feature_localizer/msg/{name}'))
    return store
