"""Entry points of the node executables: a stop signal is quiet from their first line on.

An executable imports rclpy, OpenCV and the node's module before `run_node` installs its
handlers; a Ctrl-C in that second would otherwise print a ``KeyboardInterrupt`` traceback from
somewhere inside an import. This module imports nothing heavy: it makes SIGINT, SIGTERM and
SIGHUP end the process quietly (status 0) first, then imports and runs the node.
"""

from __future__ import annotations

import importlib
import signal
from types import FrameType


def _end_quietly(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(0)


def run(node: str) -> int:
    """Import and run node module ``node``'s ``main``; its exit status."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _end_quietly)
    status: int = importlib.import_module(f'feature_localizer.nodes.{node}').main()
    return status
