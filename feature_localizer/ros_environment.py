"""Whether this Python can run the ROS 2 parts (the nodes, ``launch``): rclpy and the messages.

The toolkit (``core``, ``io``, ``sim``, ``evaluation``, the commands but ``launch``) needs
neither; a pip install without ROS has the node executables too, and they say what is missing
instead of failing on an import.
"""

from __future__ import annotations

import importlib.util

from feature_localizer.errors import FeatureLocalizerError

#: What the ROS 2 parts import: the client library and the messages rosidl generates.
ROS_MODULES = ('rclpy', 'feature_localizer.msg')


class RosUnavailableError(FeatureLocalizerError):
    """A ROS 2 part was started where ROS 2 (or the built messages) cannot be imported."""


def missing_ros_modules() -> list[str]:
    """Return the modules of `ROS_MODULES` that this Python cannot import."""
    missing = []
    for name in ROS_MODULES:
        try:
            found = importlib.util.find_spec(name) is not None
        except ImportError:
            found = False
        if not found:
            missing.append(name)
    return missing


def require_ros(what: str) -> None:
    """Raise `RosUnavailableError` naming ``what`` unless the ROS 2 parts can run."""
    missing = missing_ros_modules()
    if missing:
        raise RosUnavailableError(
            f"{what} needs ROS 2, and {' and '.join(missing)} cannot be imported here: build "
            'feature_localizer with colcon in a ROS 2 workspace and source its setup.bash '
            '(the README says how); the other commands work without ROS')
