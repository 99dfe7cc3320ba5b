"""node_container: several nodes in one process, and `launch --compose`, as real processes.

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

from conftest import installed_executable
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
    """``launch --compose --paced``: every frame processed, and each with its ground truth."""
    results = tmp_path / 'results.csv'
    graph = start_process(shutil.which('feature-localizer'), 'launch', 'evaluator',
                          '--dataset', hover, '--compose', '--paced',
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
