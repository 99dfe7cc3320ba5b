"""``feature-localizer launch``: start a node graph as processes where ``ros2 launch`` is missing.

Each node runs as its installed executable (``lib/feature_localizer/<node>``, as ``ros2 run``
starts it) with the graph's parameter file and the dataset's settings. Every node but the
localizing one shares one `node_container` process (`graphs.processes`); ``--separate`` runs
each node in a process of its own, as the thesis's graph did. The graph ends when the
bag has been played (plus ``--linger`` seconds for the last frames), when a node fails, or on
SIGINT (Ctrl-C), SIGTERM or SIGHUP; every node is then interrupted (SIGINT, as ``ros2 launch``
does), waited for, and killed if it does not end within `STOP_TIMEOUT_S`. A launcher killed
outright (SIGKILL, where it can do nothing) cannot leave its nodes running either: each node
is started with the kernel's parent-death signal (``PR_SET_PDEATHSIG``) set to SIGTERM, so it
stops itself cleanly when the launcher dies, however that happens.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import ctypes
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from types import FrameType

from feature_localizer.cli.common import CommandError, non_negative
from feature_localizer.graphs import graph_nodes, GRAPHS, NodeSpec, parameter_file, processes
from feature_localizer.package_files import package_file, PackageFileNotFoundError
from feature_localizer.ros_environment import require_ros

#: Seconds a node gets to exit after SIGINT before it is killed.
STOP_TIMEOUT_S = 10.0
#: Signals that end the graph cleanly.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: prctl(2) option: the signal the kernel sends a process when its parent dies.
PR_SET_PDEATHSIG = 1


class _StopGraphError(Exception):
    """A stop signal arrived (raised in the main thread by the signal handler)."""


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'launch', help='start a node graph (picture_align or evaluator) on a dataset',
        description="Starts the nodes of a graph as processes with the graph's parameter file "
                    '(config/GRAPH.yaml) and ends them cleanly when the bag is played, a node '
                    'fails, or on Ctrl-C.')
    parser.add_argument('graph', choices=GRAPHS)
    parser.add_argument('--dataset', required=True, metavar='DIR', help='dataset folder')
    parser.add_argument('--params-file', metavar='YAML',
                        help="parameter file (default: the package's config/GRAPH.yaml)")
    parser.add_argument('--set', action='append', default=[], metavar='NODE:NAME=VALUE',
                        help='override one parameter of one node (repeatable)')
    parser.add_argument('--linger', type=non_negative, default=2.0, metavar='S',
                        help='seconds to keep the graph up after the bag is played')
    parser.add_argument('--undistort-node', action='store_true',
                        help='undistort in image_undistort_node, as the thesis (default: the '
                             'localizing node undistorts raw sensor_msgs/Image frames itself, '
                             'one process and one transfer fewer)')
    parser.add_argument('--paced', action='store_true',
                        help='play the frames as fast as the localizing node takes them (its '
                             '~/stats paces the replay, frames delivered reliably) instead of '
                             "at the camera's rate")
    parser.add_argument('--separate', action='store_true',
                        help='run each node in a process of its own, as the thesis (default: '
                             'every node but the localizing one in one node_container process, '
                             'one executor)')
    parser.add_argument('--keep-running', action='store_true',
                        help='do not end the graph when the bag is played (the replay stays '
                             'up: its exit_when_done is false)')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status (1 if a node failed)."""
    require_ros('feature-localizer launch')
    try:
        specs = graph_nodes(args.graph, args.dataset,
                            False if args.undistort_node else None, args.paced)
    except ValueError as err:
        raise CommandError(str(err)) from None
    params_file = Path(args.params_file) if args.params_file else _package_params(args.graph)
    if not params_file.is_file():
        raise CommandError(f'{params_file}: no such parameter file')
    # kept running, the replay's process (which may hold other nodes) does not end either
    kept = ['bag_replay_node:exit_when_done=false'] if args.keep_running else []
    overrides = _overrides([*kept, *args.set], {spec.executable for spec in specs})
    started: dict[str, subprocess.Popen[bytes]] = {}
    replay = ''  # the process that holds bag_replay_node: its own, or a container
    interrupted = None
    previous = {sig: signal.signal(sig, _raise_stop) for sig in STOP_SIGNALS}
    try:
        for group in processes(specs, compose=not args.separate):
            name = _process_name(group)
            if any(spec.executable == 'bag_replay_node' for spec in group):
                replay = name
            started[name] = subprocess.Popen(_command(group, params_file, overrides),
                                             preexec_fn=_die_with_parent(os.getpid()))
        print(f'{args.graph}: started {", ".join(started)}', flush=True)
        status = _supervise(started, replay, args.linger, args.keep_running)
    except (_StopGraphError, KeyboardInterrupt) as stop:
        interrupted, status = str(stop) or 'SIGINT', 0
    finally:
        for sig in STOP_SIGNALS:  # the stopping itself is not interrupted
            signal.signal(sig, signal.SIG_IGN)
        _stop(started)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if interrupted:
        print(f'{args.graph}: interrupted ({interrupted}), every node stopped', flush=True)
    return status


def _raise_stop(signum: int, frame: FrameType | None) -> None:
    raise _StopGraphError(signal.Signals(signum).name)


def _die_with_parent(parent: int) -> Callable[[], None]:
    """Return what the child runs before exec: ask for SIGTERM when the launcher dies."""
    libc = ctypes.CDLL(None, use_errno=True)

    def prepare() -> None:
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent:  # the launcher died before prctl took effect
            os._exit(1)

    return prepare


def _supervise(processes: dict[str, subprocess.Popen[bytes]], replay: str, linger: float,
               keep_running: bool) -> int:
    """Wait until process ``replay`` is done (or a node fails); return the exit status."""
    while True:
        for name, process in processes.items():
            code = process.poll()
            if code is None:
                continue
            if name == replay and code == 0 and not keep_running:
                time.sleep(linger)  # the last frames are still on their way through the graph
                print('graph: bag played, stopping', flush=True)
                return 0
            if code != 0 or name != replay:
                print(f'graph: {name} exited with status {code}, stopping', file=sys.stderr,
                      flush=True)
                return 1
        time.sleep(0.1)


def _stop(processes: dict[str, subprocess.Popen[bytes]]) -> None:
    for process in processes.values():
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    deadline = time.monotonic() + STOP_TIMEOUT_S
    for process in processes.values():
        try:
            process.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _process_name(group: list[NodeSpec]) -> str:
    """Return a process's name in the messages: its node's, or the container's with its nodes."""
    if len(group) == 1:
        return group[0].executable
    return f"node_container ({', '.join(spec.executable for spec in group)})"


def _command(group: list[NodeSpec], params_file: Path,
             overrides: dict[str, list[str]]) -> list[str]:
    """Return the command line of a process: one node's executable, or a container's."""
    if len(group) == 1:
        spec = group[0]
        return [*_executable(spec.executable),
                *_ros_args(spec, params_file, overrides.get(spec.executable, []))]
    command = _executable('node_container')
    for spec in group:
        command += ['--node', spec.executable,
                    *_ros_args(spec, params_file, overrides.get(spec.executable, []))]
    return command


def _ros_args(spec: NodeSpec, params_file: Path, overrides: list[str]) -> list[str]:
    """Return a node's ROS arguments: the parameter file, its parameters, its remappings."""
    command = ['--ros-args', '--params-file', str(params_file)]
    for name, value in spec.parameters.items():
        text = ('[' + ', '.join(f"'{v}'" for v in value) + ']' if isinstance(value, list)
                else str(value))
        command += ['-p', f'{name}:={text}']
    for pair in overrides:
        command += ['-p', pair]
    for source, target in spec.remappings:
        command += ['-r', f'{source}:={target}']
    return command


def _executable(name: str) -> list[str]:
    """Return the installed executable of a node, else its module run by this Python."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = Path(prefix) / 'lib' / 'feature_localizer' / name
        if prefix and candidate.is_file() and os.access(candidate, os.X_OK):
            return [str(candidate)]
    return [sys.executable, '-c', 'import sys; from feature_localizer.nodes.executables '
                                  f"import run; sys.exit(run('{name}'))"]


def _package_params(graph: str) -> Path:
    try:
        return package_file(parameter_file(graph))
    except PackageFileNotFoundError as err:
        raise CommandError(str(err)) from None


def _overrides(pairs: list[str], nodes: set[str]) -> dict[str, list[str]]:
    result: dict[str, list[str]] = {}
    for pair in pairs:
        node, sep, assignment = pair.partition(':')
        name, equals, value = assignment.partition('=')
        if not sep or not equals or not name:
            raise CommandError(f'--set {pair}: expected NODE:NAME=VALUE')
        if node not in nodes:
            raise CommandError(f"--set {pair}: no node '{node}' in this graph; it has "
                               f"{', '.join(sorted(nodes))}")
        result.setdefault(node, []).append(f'{name}:={value}')
    return result
