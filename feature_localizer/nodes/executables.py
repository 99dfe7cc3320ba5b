"""Entry points of the node executables: a stop signal is quiet from their first line on.

An executable imports rclpy, OpenCV and the node's module before `run_node` installs its
handlers; a Ctrl-C in that second would otherwise print a ``KeyboardInterrupt`` traceback from
somewhere inside an import. This module imports nothing heavy: it makes SIGINT, SIGTERM and
SIGHUP end the process quietly (status 0) first, limits the C heap's arenas (`heap`), shortens
the interpreter's switch interval (`switch_interval`), then imports and runs the node.

The console scripts that setup.py declares are this module's attributes named after the nodes
(``feature_localizer.nodes.executables:bag_replay_node``); where ROS 2 cannot be imported
(a pip install of the toolkit) they say so and exit 1.
"""

from __future__ import annotations

from collections.abc import Callable
import importlib
import importlib.util
import signal
import sys
from types import FrameType

from feature_localizer.nodes.heap import limit_malloc_arenas
from feature_localizer.nodes.switch_interval import shorten_switch_interval
from feature_localizer.ros_environment import require_ros, RosUnavailableError


def _end_quietly(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(0)


def run(node: str) -> int:
    """Import and run node module ``node``'s ``main``; its exit status."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _end_quietly)
    limit_malloc_arenas()  # before any thread starts
    shorten_switch_interval()
    try:
        require_ros(node)
    except RosUnavailableError as err:
        print(f'{node}: error: {err}', file=sys.stderr)
        return 1
    status: int = importlib.import_module(f'feature_localizer.nodes.{node}').main()
    return status


def __getattr__(name: str) -> Callable[[], int]:
    """Return the console-script entry point of node ``name`` (module attribute lookup)."""
    if (not (name.endswith('_node') or name == 'node_container')
            or importlib.util.find_spec(f'{__package__}.{name}') is None):
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')

    def entry_point() -> int:
        return run(name)

    entry_point.__name__ = entry_point.__qualname__ = name
    return entry_point
