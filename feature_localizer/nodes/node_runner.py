"""The one way every node executable starts, spins and shuts down."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from feature_localizer.errors import FeatureLocalizerError


def run_node(make_node: Callable[[], Node], name: str, args: Sequence[str] | None = None) -> int:
    """Initialise rclpy, spin the node until Ctrl-C or shutdown, and clean up.

    Bad input found while the node starts (a `FeatureLocalizerError`, such as a malformed yaml
    file) is logged as one line and turns into exit status 1; nothing is left running.

    Returns
    -------
    int
        The process exit status.

    """
    rclpy.init(args=args)
    node: Node | None = None
    try:
        node = make_node()
        rclpy.spin(node)
    except FeatureLocalizerError as err:
        rclpy.logging.get_logger(name).fatal(str(err))
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
