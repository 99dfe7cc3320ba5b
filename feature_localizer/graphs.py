"""The thesis's two node graphs, defined once for the launch files and `feature-localizer launch`.

- ``picture_align``: bag_replay_node → (image_undistort_node →) picture_align_node.
- ``evaluator``: bag_replay_node → (image_undistort_node →) extractor_descriptor_evaluator_node,
  with position_rotation_transform_node turning the bag's mocap poses into ground truth and
  camera_visualisation_node drawing the cameras.

The localizing node undistorts the raw frames itself (its ``undistort_camchain``, with
image_undistort_node's code) when the bag's frames are ``sensor_msgs/Image``: one process and
one transfer of each frame fewer, which on two cores takes a third off the latency the
graph adds beyond the localizer's own time (docs/performance.md). ``undistort_in_process=False``
puts the thesis's image_undistort_node back between them, as it must for compressed frames.

``compose`` (`processes`; what `feature-localizer launch` does unless given ``--separate``) runs
every node but the localizing one in one process, with one executor (`node_container`): two
processes instead of four or five, and the messages among the nodes of one process cross no
transport.
Paced, the evaluator graph composed was faster than one process per node in 15 of 18
alternating pairs (docs/performance.md). The ROS launch files still start one process per node.

``paced`` plays the frames as fast as the localizing node takes them (bag_replay_node's
``pace_topic`` on the node's ``~/stats``) rather than at the camera's rate, and makes every
subscription to the frames reliable, so that none is lost on its way (``image_reliability``),
and has the localizing node keep as many frames waiting as the replay sends ahead
(``frame_queue``), so that none is replaced before the worker takes it.

Every node reads its section of the graph's parameter file (``config/<graph>.yaml``); what
depends on the dataset folder (bag, camchain, mocap transform, map) is set from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from feature_localizer.io.dataset import load_dataset

GRAPHS = ('picture_align', 'evaluator')
#: Paced: the frames the replay sends beyond the newest one the localizing node has reported,
#: and as many kept waiting by the node (``frame_queue``), so that none is replaced unseen.
PACED_FRAMES_AHEAD = 2
#: The graphs' localizing nodes: with ``compose``, each keeps a process of its own.
LOCALIZING_NODES = ('picture_align_node', 'extractor_descriptor_evaluator_node')


@dataclass(frozen=True)
class NodeSpec:
    """One node of a graph: its executable (the node name too), parameters and remappings."""

    executable: str
    parameters: dict[str, str | list[str]] = field(default_factory=dict)
    remappings: list[tuple[str, str]] = field(default_factory=list)


def processes(specs: list[NodeSpec], compose: bool) -> list[list[NodeSpec]]:
    """Return the graph's nodes grouped into processes: one each, or composed.

    Composed (`node_container`), the localizing node keeps its own process (its worker needs a
    core and the interpreter) and every other node shares one.
    """
    if not compose:
        return [[spec] for spec in specs]
    alone = [[spec] for spec in specs if spec.executable in LOCALIZING_NODES]
    together = [spec for spec in specs if spec.executable not in LOCALIZING_NODES]
    return [*alone, *([together] if together else [])]


def parameter_file(graph: str) -> str:
    """Package-relative path of the graph's parameter file."""
    return f'config/{graph}.yaml'


def graph_nodes(graph: str, dataset: str | Path, undistort_in_process: bool | None = None,
                paced: bool = False) -> list[NodeSpec]:
    """Return the nodes of ``graph`` (one of `GRAPHS`) for a dataset folder.

    ``undistort_in_process``: None for in-process undistortion where the frames allow it.
    ``paced``: the replay paced by the localizing node, frames delivered reliably.

    Raises
    ------
    ValueError
        For an unknown graph.
    ConfigError
        If the dataset folder is incomplete.

    """
    if graph not in GRAPHS:
        raise ValueError(f"unknown graph '{graph}'; known: {', '.join(GRAPHS)}")
    folder = load_dataset(dataset)
    frames = folder.image_stream()  # a graph without frames is refused here, not left silent
    root = str(folder.root.resolve())
    image_topic = folder.image_topic
    camera_ns = image_topic.rsplit('/', 1)[0]
    camchain = str(folder.root.resolve() / 'camchain.yaml')
    if undistort_in_process is None:
        undistort_in_process = frames.msgtype == 'sensor_msgs/msg/Image'
    if undistort_in_process and frames.msgtype != 'sensor_msgs/msg/Image':
        raise ValueError(f'undistorting in process takes sensor_msgs/Image frames; '
                         f'{image_topic} holds {frames.msgtype}')
    rect = [('image_rect', f'{camera_ns}/image_rect'),
            ('camera_info_rect', f'{camera_ns}/camera_info_rect')]
    # the replay starts once the graph's inputs have subscribers and the nodes on the way to the
    # poses have said theirs are matched (`readiness`), so that no frame is lost
    wait_for = [image_topic] if undistort_in_process else [image_topic, f'{camera_ns}/image_rect']
    localizing_node = ('picture_align_node' if graph == 'picture_align'
                       else 'extractor_descriptor_evaluator_node')
    waiting_nodes = [f'/{localizing_node}']
    replay = NodeSpec('bag_replay_node', {'bag': root, 'wait_for_topics': wait_for,
                                          'wait_for_nodes': waiting_nodes})
    frames_in: dict[str, str | list[str]] = {}
    if paced:
        replay.parameters['pace_topic'] = f'/{localizing_node}/stats'
        replay.parameters['pace_ahead'] = str(PACED_FRAMES_AHEAD)
        frames_in['image_reliability'] = 'reliable'
    front: list[NodeSpec] = []
    localizing: dict[str, str | list[str]] = {'dataset': root, **frames_in}
    if paced:
        localizing['frame_queue'] = str(PACED_FRAMES_AHEAD)
    if undistort_in_process:
        localizing['undistort_camchain'] = camchain
        rect = [('image_raw', image_topic)]
    else:
        front = [NodeSpec('image_undistort_node',
                          {'camchain_file': camchain,
                           'input_type': frames.msgtype.rsplit('/', 1)[-1], **frames_in},
                          [('image_raw', image_topic),
                           ('camera_info', f'{camera_ns}/camera_info'), *rect])]
        waiting_nodes.append(f'/{front[0].executable}')
    if graph == 'picture_align':
        return [NodeSpec(localizing_node, localizing, rect), *front, replay]
    folder.mocap_stream()  # the evaluator graph needs ground truth: checked likewise
    evaluator = NodeSpec(localizing_node, localizing, rect)
    # the replay publishes reliably: take every mocap sample, none dropped when busy
    transform = NodeSpec('position_rotation_transform_node',
                         {'transform_file': str(folder.root.resolve() / 'mocap.yaml'),
                          'input_reliability': 'reliable'},
                         [('vicon/mav/pose', folder.mocap_topic)])
    visualisation = NodeSpec('camera_visualisation_node', {'dataset': root},
                             [('estimated_pose', '/extractor_descriptor_evaluator_node/pose')])
    wait_for += [folder.mocap_topic, '/mav/pose_ground_truth']
    waiting_nodes.append(f'/{transform.executable}')
    return [evaluator, transform, visualisation, *front, replay]
