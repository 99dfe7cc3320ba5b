"""node_container: several nodes in one process, and `launch`'s composed graph, as real processes.

The container's command line is split as its docstring says; a replay and a transform node in
one container pass every mocap sample of a bag on, the last ones included, and end by
themselves; a node that cannot start ends the container with its name and reason; the composed
evaluator graph localizes every frame of a paced bag, with its ground truth, in two processes.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
import shutil
import time

from conftest import child_pids, installed_executable
import numpy as np
import pytest

from feature_localizer.core.mocap_transform import load_mocap_transform
from feature_localizer.io.bag_reader import BagReader
from feature_localizer.io.dataset import load_dataset
from feature_localizer.io.pose_messages import pose_of_message

pytestmark = pytest.mark.ros  # needs ROS 2 and the colcon build

EVALUATOR = 'extractor_descriptor_evaluator_node'


@pytest.fixture(scope='module')
def hover(rendered_flight) -> Path:
    """3 s of hover_rotate (61 frames, 361 mocap samples)."""
    return rendered_flight('hover_rotate', 3.0)


def test_the_command_line_is_split_into_each_nodes_own_arguments():
    from feature_localizer.nodes.node_container import split_command_line

    everyone, nodes = split_command_line([
        '--ros-args', '--log-level', 'warn',
        '--node', 'bag_replay_node', '--ros-args', '-p', 'rate:=2.0',
        '--node', 'camera_visualisation_node', '--ros-args', '-r', 'a:=b'])
    assert everyone == ['--ros-args', '--log-level', 'warn']
    assert list(nodes) == ['bag_replay_node', 'camera_visualisation_node']  # in order
    assert nodes['bag_replay_node'] == ['--ros-args', '-p', 'rate:=2.0']
    assert nodes['camera_visualisation_node'] == ['--ros-args', '-r', 'a:=b']


@pytest.mark.parametrize(('argv', 'complaint'), [
    ([], 'no node named'),
    (['--ros-args', '-p', 'x:=1'], 'no node named'),
    (['--node'], '--node wants a node name'),
    (['--node', '--ros-args'], '--node wants a node name'),
    (['--node', 'talker'], "unknown node 'talker'; a container holds bag_replay_node"),
    (['--node', 'bag_replay_node', '--node', 'bag_replay_node'],
     "node 'bag_replay_node' is named twice"),
])
def test_a_bad_command_line_is_refused_saying_why(argv, complaint, start_process):
    container = start_process(installed_executable('node_container'), *argv)
    assert container.wait() == 1
    out, err = container.output()
    assert f'node_container: error: {complaint}' in err, container.log()
    assert 'Traceback' not in err


def test_a_node_that_cannot_start_ends_the_container_naming_it(hover, start_process, tmp_path):
    missing = tmp_path / 'no_such_mocap.yaml'
    container = start_process(
        installed_executable('node_container'),
        '--node', 'camera_visualisation_node', '--ros-args', '-p', f'dataset:={hover}',
        '--node', 'position_rotation_transform_node', '--ros-args',
        '-p', f'transform_file:={missing}')
    assert container.wait(60) == 1, container.log()
    err = container.output()[1]
    assert '[position_rotation_transform_node]' in err and str(missing) in err, err
    assert 'Traceback' not in err


def test_a_replay_and_a_transform_in_one_container_pass_on_every_sample(
        hover, ros_context, spin_until, start_process):
    """Every mocap sample of the bag comes out transformed, the last ones too.

    The container ends by itself once the bag is played, after the transform node has passed
    them on.
    """
    from geometry_msgs.msg import PoseStamped
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from feature_localizer.nodes.readiness import InputsMatched

    folder = load_dataset(hover)
    transform = load_mocap_transform(hover / 'mocap.yaml')
    expected = {}
    with BagReader(folder.bag) as bag:
        for item in bag.messages([folder.mocap_topic]):
            stamp, T_mocap_body = pose_of_message(item.message)
            expected[round(stamp, 6)] = transform.camera_in_world(T_mocap_body)
    assert len(expected) > 300

    node = rclpy.create_node('container_test', context=ros_context)
    got = []
    truth = node.create_subscription(PoseStamped, '/mav/pose_ground_truth', got.append,
                                     QoSProfile(depth=5000,
                                                reliability=ReliabilityPolicy.RELIABLE))
    InputsMatched(node).watch(truth)  # tells the replay when it may start
    container = start_process(
        installed_executable('node_container'),
        '--node', 'position_rotation_transform_node', '--ros-args',
        '-p', f'transform_file:={hover / "mocap.yaml"}', '-p', 'input_reliability:=reliable',
        '-r', f'vicon/mav/pose:={folder.mocap_topic}',
        '--node', 'bag_replay_node', '--ros-args', '-p', f'bag:={hover}', '-p', 'rate:=3.0',
        '-p', f"wait_for_topics:=['{folder.mocap_topic}', '/mav/pose_ground_truth']",
        '-p', "wait_for_nodes:=['/position_rotation_transform_node', '/container_test']")
    assert spin_until([node], lambda: container.process.poll() is not None, 120), \
        container.log()
    assert container.wait() == 0, container.log()
    assert spin_until([node], lambda: len(got) >= len(expected), 10), (len(got), len(expected))
    assert len(got) == len(expected)
    for msg in got:
        stamp, T = pose_of_message(msg)
        want = expected[round(stamp, 6)]
        assert np.allclose(T.t, want.t, atol=1e-9)
        assert np.allclose(T.R, want.R, atol=1e-9)
    node.destroy_node()


def test_the_composed_evaluator_graph_localizes_every_frame_in_two_processes(
        hover, start_process, tmp_path):
    """``launch --paced`` (composed: the default): every frame processed, with its ground truth."""
    results = tmp_path / 'results.csv'
    graph = start_process(shutil.which('feature-localizer'), 'launch', 'evaluator',
                          '--dataset', hover, '--paced',
                          '--set', f'{EVALUATOR}:results_csv={results}',
                          '--set', f'{EVALUATOR}:truth_wait=60.0')
    assert graph.wait(240) == 0, graph.log()
    out = graph.output()[0]
    assert (f'evaluator: started {EVALUATOR}, node_container (position_rotation_transform_node'
            ', camera_visualisation_node, bag_replay_node)') in out, graph.log()
    frames = load_dataset(hover).image_stream().count
    rows = list(csv.DictReader(results.read_text().splitlines()))
    assert len(rows) == frames, graph.log()
    localized = [r for r in rows if r['localized'] == '1']
    assert len(localized) >= 0.9 * frames
    # truth came, through the container's transform node, for every frame that the mocap
    # covers (on the camera's clock), and the poses agree with it
    track = load_dataset(hover).ground_truth().track
    covered = [r for r in rows if track.stamps[0] <= float(r['stamp']) <= track.stamps[-1]]
    assert len(covered) >= frames - 2
    assert all(math.isfinite(float(r['true_z'])) for r in covered)
    assert max(float(r['position_error_rel_height']) for r in localized
               if r in covered) < 0.01


def test_a_composed_graph_kept_running_outlives_its_bag(hover, ros_context, spin_until,
                                                         start_process):
    """``--keep-running``: the container holding the replay stays up once the bag is played.

    Else it would end a second after the replay (`node_runner.DRAIN_S`), and the transform
    and visualisation nodes with it, while the graph was meant to keep running: its transform
    node still turns a mocap pose sent well after that into ground truth.
    """
    from geometry_msgs.msg import PoseStamped
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from feature_localizer.core.rigid_transform import RigidTransform
    from feature_localizer.nodes.conversions import rigid_to_pose
    from feature_localizer.nodes.node_runner import DRAIN_S

    node = rclpy.create_node('kept_running_test', context=ros_context)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=rclpy.qos.DurabilityPolicy.TRANSIENT_LOCAL)
    done = []
    node.create_subscription(String, '/bag_replay_node/done', done.append, latched)
    truth = []
    node.create_subscription(PoseStamped, '/mav/pose_ground_truth', truth.append, 100)
    mocap = node.create_publisher(PoseStamped, load_dataset(hover).mocap_topic, 10)
    graph = start_process(shutil.which('feature-localizer'), 'launch', 'evaluator',
                          '--dataset', hover, '--keep-running')
    assert spin_until([node], lambda: bool(done), 120), graph.log()
    played = time.monotonic()
    assert 'played' in done[0].data
    pids = child_pids(graph.process.pid)
    assert len(pids) == 2  # the evaluator, and the container with the replay
    assert not spin_until([node], lambda: any(not Path(f'/proc/{pid}').exists()
                                              for pid in pids) or graph.process.poll() is not None,
                          3 * DRAIN_S)
    assert time.monotonic() - played >= 3 * DRAIN_S
    sent = PoseStamped()
    sent.header.stamp.sec, sent.header.frame_id = 1_900_000_000, 'vicon'
    sent.pose = rigid_to_pose(RigidTransform.from_rotation_translation(np.eye(3), [1.0, 2.0, 3.0]))

    def answered() -> bool:
        mocap.publish(sent)  # until the transform node hears it
        return any(m.header.stamp.sec == 1_900_000_000 for m in truth)

    assert spin_until([node], answered, 30), graph.log()
    assert graph.interrupt(60) == 0, graph.log()
    node.destroy_node()
