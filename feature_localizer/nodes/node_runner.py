"""The one way every node executable starts, spins and shuts down.

Shutdown is ordered here, not by rclpy's signal handler: SIGINT (Ctrl-C, also when a terminal
sends it to the whole process group), SIGTERM and SIGHUP only ask the spin loop to stop; the
node then stops its own threads (`Node.destroy_node`) while its context is still valid, and only
then is the context shut down. rclpy's handler would shut the context down at once, under the
feet of a worker thread still publishing ("publisher's context is invalid") or of the executor
building its wait set. A signal that comes while the node is still being built ends the
start-up at once, quietly. A node that ends by itself (the replay, once the bag is played) sets
its ``exit_requested`` event (a `threading.Event` attribute) instead of shutting the context
down from its own thread.

The executor is rclpy's ``EventsExecutor`` (its wait and dispatch in C++; experimental in the
rclpy of Jazzy, 7.1, and of Kilted): at the mocap rate the ``SingleThreadedExecutor``, which
builds a wait set in Python for every callback, cost the evaluator's main thread 29 % of a core
against 9 %, the transform node 22 % against 13 %, on this two-core machine where the worker
needs every cycle. ``FEATURE_LOCALIZER_EXECUTOR=single`` (or an rclpy without it) runs the
``SingleThreadedExecutor``.

Nothing a node published last is lost on the way out: the node's ``finish()`` (if it has one)
stops its threads and publishes what is still pending, then every reliable publisher waits
(at most `DELIVERY_TIMEOUT_S` in all) until its subscribers have acknowledged everything, and
only then is the node destroyed. A DDS writer destroyed at once drops what is unacknowledged.

A node that crashes in native code (a segmentation fault in OpenCV, DDS or the executor) prints
the Python stack of each of its threads to stderr first (`faulthandler`), so the launcher's
output says where it died.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
import faulthandler
import os
import signal
import sys
import threading
import time
from types import FrameType

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import ok, try_shutdown

from feature_localizer.errors import FeatureLocalizerError

#: Signals that end a node cleanly.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: Longest wait of the spin loop, so that a stop request is seen within it.
SPIN_SLICE_S = 0.1
#: Longest wait at shutdown for subscribers to acknowledge the last messages, all publishers.
DELIVERY_TIMEOUT_S = 2.0
#: Seconds the other nodes of a process spin on once its nodes that end by themselves have.
DRAIN_S = 1.0
#: Environment variable choosing the executor: ``events`` (default) or ``single``.
EXECUTOR_VARIABLE = 'FEATURE_LOCALIZER_EXECUTOR'


class _StartInterruptedError(Exception):
    """A stop signal arrived while the node was still being built."""


class StopRequest:
    """Set by a stop signal; while the node starts, a signal also interrupts the start-up."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.starting = True

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        """Handle a stop signal."""
        self.event.set()
        if self.starting:
            self.starting = False  # raise once; the clean-up that follows is not interrupted
            raise _StartInterruptedError(signal.Signals(signum).name)


@contextmanager
def stop_signals_handled(request: StopRequest) -> Iterator[None]:
    """Route the stop signals to ``request`` inside the block (main thread only)."""
    previous = {sig: signal.signal(sig, request) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_node(make_node: Callable[[], Node], name: str, args: Sequence[str] | None = None) -> int:
    """Initialise rclpy, spin the node until a stop signal or shutdown, and clean up.

    Bad input found while the node starts (a `FeatureLocalizerError`: a malformed yaml file, a
    refused parameter value) is logged as one line and turns into exit status 1; nothing is left
    running. A stop signal, at any time, ends the node with status 0 and no traceback.

    Returns
    -------
    int
        The process exit status.

    """
    return run_nodes({name: make_node}, args)


def run_nodes(makers: Mapping[str, Callable[[], Node]], args: Sequence[str] | None = None,
              drain_s: float = DRAIN_S) -> int:
    """Run several nodes in this process as `run_node` runs one, spun by one executor.

    They are built in order (``makers``: node name, for the log, and what builds it). The
    process ends on a stop signal, or once every node that ends by itself (an ``exit_requested``
    event) has asked to: the others then spin ``drain_s`` seconds more, so that they take and
    pass on what it sent last (the replay's last mocap samples, for a transform node beside it),
    and all are finished and destroyed in order. A node that fails to start (a
    `FeatureLocalizerError`) is logged under its name and ends the process with status 1; the
    nodes built before it are destroyed.

    Returns
    -------
    int
        The process exit status.

    """
    faulthandler.enable(all_threads=True)
    request = StopRequest()
    nodes: list[Node] = []
    executor: Executor | None = None
    name = next(iter(makers), 'node')
    with stop_signals_handled(request):
        try:
            rclpy.init(args=None if args is None else list(args),
                       signal_handler_options=SignalHandlerOptions.NO)
        except (RCLError, RuntimeError) as err:  # e.g. a malformed --params-file
            print(f'[FATAL] [{name}]: cannot start: {_one_line(err)}', file=sys.stderr)
            return 1
        except _StartInterruptedError:
            return 0
        try:
            for name in makers:  # the name is the one logged if this node fails to start
                nodes.append(makers[name]())
            request.starting = False
            executor = new_executor()
            for node in nodes:
                executor.add_node(node)
            _spin(executor, nodes, request.event, drain_s)
        except FeatureLocalizerError as err:
            request.starting = False
            rclpy.logging.get_logger(name).fatal(str(err))
            return 1
        except (_StartInterruptedError, KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            request.starting = False
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            for node in nodes:
                finish_and_destroy(node)
            try_shutdown()
    return 0


def _spin(executor: Executor, nodes: Sequence[Node], stop: threading.Event,
          drain_s: float) -> None:
    """Spin until ``stop``, shutdown, or the nodes that end by themselves have (then drain)."""
    ending = [done for done in (getattr(node, 'exit_requested', None) for node in nodes)
              if isinstance(done, threading.Event)]
    drain_until: float | None = None
    while not stop.is_set() and ok():
        if drain_until is None and ending and all(done.is_set() for done in ending):
            if len(ending) == len(nodes):
                return
            drain_until = time.monotonic() + drain_s
        if drain_until is not None and time.monotonic() >= drain_until:
            return
        executor.spin_once(timeout_sec=SPIN_SLICE_S)


def new_executor() -> Executor:
    """Return the executor a node spins in (module docstring): events, unless told single.

    Raises
    ------
    FeatureLocalizerError
        If the environment names another.

    """
    choice = os.environ.get(EXECUTOR_VARIABLE, 'events')
    if choice not in ('events', 'single'):
        raise FeatureLocalizerError(f'{EXECUTOR_VARIABLE}={choice!r}: must be events or single')
    if choice == 'events':
        try:
            from rclpy.experimental.events_executor import EventsExecutor
        except ImportError:  # an rclpy without it
            return SingleThreadedExecutor()
        return EventsExecutor()
    return SingleThreadedExecutor()


def finish_and_destroy(node: Node) -> None:
    """Let the node finish, deliver what it published, then destroy it (module docstring)."""
    finish = getattr(node, 'finish', None)
    if finish is not None:
        finish()
    deadline = time.monotonic() + DELIVERY_TIMEOUT_S
    for publisher in list(node.publishers):
        left = deadline - time.monotonic()
        if left <= 0:
            break
        publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
    node.destroy_node()


def _one_line(err: BaseException) -> str:
    return ' '.join(str(err).split())
