"""Several of the package's nodes in one process, spun by one executor.

    node_container [GLOBAL-ROS-ARGS] --node NODE [--ros-args ...] [--node NODE [--ros-args ...]]...

Each ``NODE`` is the name of one of the package's node executables (`COMPOSABLE`); the
arguments after it, up to the next ``--node``, are that node's own ROS arguments (rclpy's
``cli_args``: its parameter file, ``-p`` values and ``-r`` remappings apply to it alone). What
comes before the first ``--node`` applies to every node of the process.

Why: on two cores, each node process is another interpreter with its own DDS participant and
its own threads, and every message between two of them crosses the shared-memory transport.
Between nodes of one process Fast DDS delivers without a transport (rclpy has no intra-process
communication of its own and no loaned messages: ros2/rclpy#889, so each message is still
serialized once). ``feature-localizer launch`` runs every node of a graph but the localizing
one in one container, and the localizing node, whose worker needs a core and the interpreter,
in its own process (``--separate``: each node in its own). Every node stays available as its
own executable too.

The process ends as `node_runner.run_nodes` says: on a stop signal, or once its nodes that end
by themselves (the replay, when its bag is played) have, the others spinning a second more to
pass on what it sent last. Exit status 1 for an unknown node or one that fails to start.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import importlib
import sys

from rclpy.node import Node

from feature_localizer.nodes.node_runner import run_nodes

#: The nodes a container can hold: the executable's name, and its class in the module of that
#: name (``feature_localizer.nodes.<name>``).
COMPOSABLE = {
    'bag_replay_node': 'BagReplayNode',
    'image_undistort_node': 'ImageUndistortNode',
    'position_rotation_transform_node': 'PositionRotationTransformNode',
    'camera_visualisation_node': 'CameraVisualisationNode',
    'mavlink_bridge_node': 'MavlinkBridgeNode',
    'picture_align_node': 'PictureAlignNode',
    'extractor_descriptor_evaluator_node': 'ExtractorDescriptorEvaluatorNode',
}
#: The word that starts each node's part of the command line.
NODE_FLAG = '--node'


class ContainerUsageError(ValueError):
    """The command line names no node, an unknown one, or one twice."""


def split_command_line(args: Sequence[str]) -> tuple[list[str], dict[str, list[str]]]:
    """Return the arguments for every node, and each node's own (its ``cli_args``), in order.

    Raises
    ------
    ContainerUsageError
        Saying what is wrong with the command line.

    """
    global_args: list[str] = []
    nodes: dict[str, list[str]] = {}
    current: list[str] = global_args
    words = iter(args)
    for word in words:
        if word != NODE_FLAG:
            current.append(word)
            continue
        name = next(words, None)
        if name is None or name.startswith('-'):
            raise ContainerUsageError(f'{NODE_FLAG} wants a node name')
        if name not in COMPOSABLE:
            raise ContainerUsageError(f"unknown node '{name}'; a container holds "
                                      f"{', '.join(COMPOSABLE)}")
        if name in nodes:
            raise ContainerUsageError(f"node '{name}' is named twice: its name must be unique")
        current = nodes[name] = []
    if not nodes:
        raise ContainerUsageError(f'no node named: {NODE_FLAG} NODE [--ros-args ...], repeated')
    return global_args, nodes


def node_maker(name: str, cli_args: list[str]) -> Callable[[], Node]:
    """Return what builds node ``name`` with its own ROS arguments."""
    node_class = getattr(importlib.import_module(f'feature_localizer.nodes.{name}'),
                         COMPOSABLE[name])

    def make() -> Node:
        node: Node = node_class(cli_args=cli_args)
        return node

    return make


def main(args: Sequence[str] | None = None) -> int:
    """Run the nodes the command line names until they end or a stop signal; exit status."""
    argv = list(sys.argv if args is None else args)  # as rclpy takes them: the program first
    try:
        global_args, nodes = split_command_line(argv[1:])
    except ContainerUsageError as err:
        print(f'node_container: error: {err}', file=sys.stderr)
        return 1
    return run_nodes({name: node_maker(name, cli_args) for name, cli_args in nodes.items()},
                     [*argv[:1], *global_args])
