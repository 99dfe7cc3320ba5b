"""The nodes one at a time as real processes: replay, undistortion, picture_align, bad input."""

from __future__ import annotations

from pathlib import Path

from conftest import child_pids, installed_executable
import numpy as np
import pytest

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.undistortion import Undistorter
from feature_localizer.io.bag_writer import BagWriter
from feature_localizer.io.image_messages import image_to_array

pytestmark = pytest.mark.ros  # needs ROS 2 and the colcon build

CAMERA = CameraModel.pinhole(160, 120, 120.0, 121.0, 79.5, 59.5, 'radtan',
                             [-0.28, 0.07, 0.0002, 1.8e-5], 'cam0')


@pytest.fixture(scope='module')
def small_dataset(rendered_flight) -> Path:
    """3 s of z_sweep as a dataset folder."""
    return rendered_flight('z_sweep', 3.0)


def flat_frames_bag(bag: Path, frames: int) -> Path:
    """Write a ROS 1 bag of ``frames`` flat 160 × 120 frames on /cam0/image_raw at 20 Hz."""
    with BagWriter(bag, 'ros1') as writer:
        for i in range(frames):
            stamp = 5 * 10**9 + i * 50_000_000
            writer.write('/cam0/image_raw', stamp, writer.build.image(
                stamp, 'cam0', np.full((120, 160), i, np.uint8), 'mono8'))
    return bag


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def test_replay_of_a_ros1_bag_plays_the_chosen_topics_from_the_offset_with_clock_and_done(
        tmp_path, ros_context, spin_until, start_process):
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import String

    bag = tmp_path / 'flight.bag'
    frames = [np.full((120, 160), i, np.uint8) + np.arange(160, dtype=np.uint8)
              for i in range(20)]
    with BagWriter(bag, 'ros1') as writer:
        for i, frame in enumerate(frames):
            stamp = 5 * 10**9 + i * 50_000_000
            writer.write('/cam0/image_raw', stamp,
                         writer.build.image(stamp, 'cam0', frame, 'mono8'))
            writer.write('/other', stamp, writer.build.camera_info(stamp, 'cam0', CAMERA))
    node = rclpy.create_node('replay_test', context=ros_context)
    images, clocks, done, others = [], [], [], []
    node.create_subscription(Image, '/cam0/image_raw', images.append, 50)
    node.create_subscription(CameraInfo, '/other', others.append, 50)
    node.create_subscription(Clock, '/clock', clocks.append, 200)
    node.create_subscription(String, '/bag_replay_node/done', done.append, QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    replay = start_process(
        installed_executable('bag_replay_node'), '--ros-args', '-p', f'bag:={bag}',
        '-p', 'rate:=4.0', '-p', 'start_offset:=0.5', '-p', "topics:=['/cam0/image_raw']",
        '-p', "wait_for_topics:=['/cam0/image_raw', '/clock']", '-p', 'exit_when_done:=false')
    # ~/done is another topic: it may be taken before the last frames; wait for all of them
    assert spin_until([node], lambda: len(done) == 1 and len(images) >= 10
                      and len(clocks) >= 10, 60), replay.log()
    # 0.5 s of 1 s skipped: frames 10..19, bit-exact, in order, each after its /clock
    assert [stamp_ns(m) for m in images] == [5 * 10**9 + i * 50_000_000 for i in range(10, 20)]
    for msg, frame in zip(images, frames[10:], strict=True):
        assert np.array_equal(image_to_array(msg), frame)
    assert [c.clock.sec * 10**9 + c.clock.nanosec for c in clocks] == [
        stamp_ns(m) for m in images]
    assert others == [] and 'played 10 messages of 1 topics' in done[0].data
    assert replay.process.poll() is None  # exit_when_done false: still up
    assert replay.interrupt() == 0
    node.destroy_node()


def test_replay_refuses_a_topic_the_bag_lacks(tmp_path, start_process):
    bag = tmp_path / 'bag'
    with BagWriter(bag) as writer:
        writer.write('/a', 1, writer.build.camera_info(1, 'cam0', CAMERA))
    replay = start_process(installed_executable('bag_replay_node'), '--ros-args', '-p',
                           f'bag:={bag}', '-p', "topics:=['/b']")
    assert replay.wait(30) == 1
    assert "parameter 'topics': /b not in" in replay.output()[1]
    assert 'Traceback' not in replay.output()[1]


def started_undistort_node(name, ros_context, spin_until, start_process):
    """The undistortion node (camera model from camera_info) and a test node wired to it.

    Returns the test node, its image_raw and camera_info publishers, the list image_rect
    messages arrive in, and the started process.
    """
    import rclpy
    from sensor_msgs.msg import CameraInfo, Image

    node = rclpy.create_node(name, context=ros_context)
    rectified = []
    node.create_subscription(Image, 'image_rect', rectified.append, 10)
    images = node.create_publisher(Image, 'image_raw', 10)
    camera_info = node.create_publisher(CameraInfo, 'camera_info', 10)
    undistort = start_process(installed_executable('image_undistort_node'))
    assert spin_until([node], lambda: images.get_subscription_count() > 0
                      and camera_info.get_subscription_count() > 0
                      and node.count_publishers('image_rect') > 0), undistort.log()
    return node, images, camera_info, rectified, undistort


def test_undistort_node_follows_camera_info_and_skips_frames_of_the_wrong_size(
        ros_context, spin_until, start_process):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import CameraInfo
    from std_msgs.msg import Header

    from feature_localizer.nodes.conversions import image_message, model_to_camera_info

    node, images, camera_info, rectified, undistort = started_undistort_node(
        'undistort_test', ros_context, spin_until, start_process)
    infos, diagnostics = [], []
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 50)
    node.create_subscription(CameraInfo, 'camera_info_rect', infos.append, 10)
    rng = np.random.default_rng(3)
    frame = rng.integers(0, 256, (120, 160), dtype=np.uint8)
    header = Header(frame_id='cam0')
    header.stamp.sec = 7

    def send(pixels):
        camera_info.publish(model_to_camera_info(CAMERA, header))
        images.publish(image_message(pixels, 'mono8', header))

    # until the model has arrived frames are skipped; send until one comes back
    assert spin_until([node], lambda: send(np.zeros((60, 80), np.uint8)) or send(frame)
                      or (len(rectified) > 0 and len(infos) > 0), 30), undistort.log()
    expected = Undistorter(CAMERA).undistort_image(frame)
    assert np.array_equal(image_to_array(rectified[-1]), expected)
    assert list(infos[-1].d) == [] or not any(infos[-1].d)
    assert np.allclose(np.asarray(infos[-1].k).reshape(3, 3), CAMERA.K)
    assert all(m.width == 160 for m in rectified)  # the 80×60 frames never came through
    # the skips are counted on /diagnostics (waited for there, not in the log while it runs)
    assert spin_until([node], lambda: send(np.zeros((60, 80), np.uint8)) or any(
        kv.key == 'skipped (wrong frame size)' and int(kv.value) > 0
        for array in diagnostics for status in array.status for kv in status.values), 30)
    assert undistort.process.poll() is None
    assert undistort.interrupt() == 0
    node.destroy_node()
    assert 'frame is 80×60, the calibration 160×120' in undistort.output()[1]


def test_undistort_node_converts_bayer_and_nv12_frames_before_it_resamples_them(
        ros_context, spin_until, start_process):
    import cv2
    from std_msgs.msg import Header

    from feature_localizer.nodes.conversions import image_message, model_to_camera_info

    node, images, camera_info, rectified, undistort = started_undistort_node(
        'undistort_encodings_test', ros_context, spin_until, start_process)
    y, x = np.mgrid[0:120, 0:160]
    colours = np.dstack([40 + x, 60 + y, 220 - x // 2 - y]).astype(np.uint8)
    raw = colours[:, :, 1].copy()  # an RGGB mosaic: R, G / G, B
    raw[0::2, 0::2], raw[1::2, 1::2] = colours[0::2, 0::2, 2], colours[1::2, 1::2, 0]
    i420 = cv2.cvtColor(colours, cv2.COLOR_BGR2YUV_I420)
    chroma = np.empty((60, 160), np.uint8)
    chroma[:, 0::2], chroma[:, 1::2] = i420[120:150].reshape(60, 80), i420[150:].reshape(60, 80)
    nv12 = np.vstack([i420[:120], chroma])
    frames = {'bayer_rggb8': (raw, cv2.cvtColor(raw, cv2.COLOR_BayerBG2BGR)),
              'nv12': (nv12, cv2.cvtColor(nv12, cv2.COLOR_YUV2BGR_NV12))}
    undistorter = Undistorter(CAMERA)
    for second, (encoding, (stored, bgr)) in enumerate(frames.items(), start=1):
        header = Header(frame_id='cam0')
        header.stamp.sec = second

        def send(header=header, stored=stored, encoding=encoding):
            camera_info.publish(model_to_camera_info(CAMERA, header))
            images.publish(image_message(stored, encoding, header))

        assert spin_until([node], lambda second=second: send() or any(
            m.header.stamp.sec == second for m in rectified), 30), undistort.log()
        out = next(m for m in rectified if m.header.stamp.sec == second)
        assert out.encoding == 'bgr8' and (out.height, out.width) == (120, 160), encoding
        assert np.array_equal(image_to_array(out), undistorter.undistort_image(bgr)), encoding
    assert undistort.interrupt() == 0


def test_picture_align_graph_publishes_statistics_and_footprints(small_dataset, ros_context,
                                                                 spin_until, start_process):
    import shutil

    from geometry_msgs.msg import PolygonStamped
    import rclpy

    from feature_localizer.msg import FrameStatistics

    node = rclpy.create_node('picture_align_test', context=ros_context)
    stats, footprints = [], []
    node.create_subscription(FrameStatistics, '/picture_align_node/stats', stats.append, 100)
    node.create_subscription(PolygonStamped, '/picture_align_node/footprint', footprints.append,
                             100)
    # the bag loops, so whenever this test's subscriptions are matched, frames keep coming
    graph = start_process(shutil.which('feature-localizer'), 'launch', 'picture_align',
                          '--dataset', small_dataset, '--set',
                          'picture_align_node:algorithm=SIFT', '--set',
                          'bag_replay_node:loop=true', '--keep-running')
    assert spin_until([node], lambda: len(stats) >= 12 and len(footprints) >= 10, 120), \
        graph.log()
    assert graph.interrupt(60) == 0, graph.log()
    node.destroy_node()
    assert all(s.algorithm == 'SIFT' for s in stats)
    localized = [s for s in stats if s.localized]
    assert len(localized) >= 0.8 * len(stats)
    assert all(s.inliers <= s.matches <= s.features_frame for s in stats)
    # every frame says which check decided: none for a localized one, one for the others
    assert all(s.check == '' for s in localized)
    assert all(s.check and s.failure for s in stats if not s.localized)
    assert all(s.total_ms >= s.detect_ms > 0 for s in localized)
    assert all(s.features_map == stats[0].features_map > 1000 for s in stats)
    processed = [s.frames_processed for s in stats]
    assert processed == sorted(processed) and len(set(processed)) == len(processed)
    assert all(len(f.polygon.points) == 5 for f in footprints)


def test_a_flight_mode_node_builds_its_map_index_before_the_first_frame(
        small_dataset, ros_context, spin_until, start_process):
    """Undistorting in-process, it knows its camera at start-up: it prepares, unasked."""
    from rcl_interfaces.msg import Log
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile

    listener = rclpy.create_node('preparation_test', context=ros_context)
    logged = []
    # /rosout keeps its last messages for late subscribers (transient local)
    listener.create_subscription(Log, '/rosout', logged.append,
                                 QoSProfile(depth=1000,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
    node = start_process(installed_executable('extractor_descriptor_evaluator_node'),
                         '--ros-args', '-p', f'dataset:={small_dataset}', '-p', 'mode:=flight',
                         '-p', f'undistort_camchain:={small_dataset / "camchain.yaml"}')
    # no frame is ever sent: the index is loaded (and logged) all the same
    assert spin_until([listener], lambda: any(
        m.name == 'extractor_descriptor_evaluator_node' and m.msg.startswith('map index: ')
        for m in logged), 120), node.log()
    listener.destroy_node()
    assert node.interrupt(60) == 0, node.log()


def test_a_paced_replay_warns_of_a_best_effort_frame_subscriber(tmp_path, ros_context,
                                                                 spin_until, start_process):
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    from feature_localizer.msg import FrameStatistics

    bag = flat_frames_bag(tmp_path / 'flight.bag', 3)
    node = rclpy.create_node('lossy_test', context=ros_context)
    reports = node.create_publisher(FrameStatistics, '/lossy_test/stats', 10)

    def report(image):  # acknowledge each frame, as a localizing node's ~/stats does
        reports.publish(FrameStatistics(header=image.header))

    node.create_subscription(Image, '/cam0/image_raw', report, qos_profile_sensor_data)
    # a frame this subscriber misses is given up after 1 s: the replay ends either way
    replay = start_process(
        installed_executable('bag_replay_node'), '--ros-args', '-p', f'bag:={bag}',
        '-p', 'pace_topic:=/lossy_test/stats', '-p', 'pace_timeout:=1.0',
        '-p', "wait_for_topics:=['/cam0/image_raw']")
    assert spin_until([node], lambda: replay.process.poll() is not None, 60), replay.log()
    assert replay.wait() == 0
    err = replay.output()[1]
    assert ('/cam0/image_raw has 1 best-effort subscriber(s): a frame one misses is given '
            'up') in err, err
    assert 'played 3 messages of 1 topics' in err, err


def test_the_replay_waits_for_the_nodes_it_is_told_to_until_their_inputs_are_matched(
        tmp_path, ros_context, spin_until, start_process):
    """``wait_for_nodes``: a node's word (`readiness`) that its inputs have their publishers."""
    import rclpy
    from sensor_msgs.msg import Image
    from std_msgs.msg import Empty

    from feature_localizer.nodes.readiness import InputsMatched

    bag = flat_frames_bag(tmp_path / 'flight.bag', 5)
    node = rclpy.create_node('readiness_test', context=ros_context)
    matched = InputsMatched(node)
    # frames are taken in the same executor as the announcement: the order here is exact
    frames = []
    node.create_subscription(Image, '/cam0/image_raw',
                             lambda m: frames.append(matched.announced), 50)
    matched.watch(node.create_subscription(Empty, '/readiness_test/input', lambda _: None, 1))
    replay = start_process(
        installed_executable('bag_replay_node'), '--ros-args', '-p', f'bag:={bag}',
        '-p', "wait_for_topics:=['/cam0/image_raw']",
        '-p', "wait_for_nodes:=['/readiness_test']")
    # the replay is up and its frames' topic has this subscriber: only the word is missing
    assert spin_until([node], lambda: node.count_publishers('/cam0/image_raw') > 0, 60)
    assert not matched.announced
    node.create_publisher(Empty, '/readiness_test/input', 1)
    assert spin_until([node], lambda: len(frames) == 5, 60), replay.log()
    assert frames == [True] * 5  # every frame came after the announcement (taken in order)
    assert replay.wait() == 0
    assert 'still waiting' not in replay.output()[1]

    # a node that never says so is waited for wait_timeout, then named (the part of this test
    # that fails when the replay does not wait: above, the frames may come late anyway)
    silent = start_process(
        installed_executable('bag_replay_node'), '--ros-args', '-p', f'bag:={bag}',
        '-p', "wait_for_nodes:=['/never_ready']", '-p', 'wait_timeout:=0.5')
    assert silent.wait(60) == 0
    assert ('still waiting for /never_ready (its inputs) after 0.5 s; playing anyway'
            in silent.output()[1]), silent.log()
    node.destroy_node()


def test_a_node_says_its_inputs_are_matched_again_for_a_listener_that_missed_it(
        ros_context, spin_until):
    """The word is repeated (`readiness.REPEAT_PERIOD_S`).

    A volatile subscription made after the first announcement, which transient-local
    durability does not serve, still hears it.
    """
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Empty, String

    from feature_localizer.nodes import readiness

    node = rclpy.create_node('repeating_test', context=ros_context)
    matched = readiness.InputsMatched(node)
    matched.watch(node.create_subscription(Empty, '/repeating_test/input', lambda _: None, 1))
    node.create_publisher(Empty, '/repeating_test/input', 1)
    assert spin_until([node], lambda: matched.announced, 30)
    listener = rclpy.create_node('late_listener', context=ros_context)
    heard = []
    listener.create_subscription(String, readiness.TOPIC, lambda m: heard.append(m.data),
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    assert spin_until([node, listener], lambda: '/repeating_test' in heard, 30)
    listener.destroy_node()
    node.destroy_node()


def test_a_paced_replay_gives_a_slow_node_every_frame(small_dataset, ros_context, spin_until,
                                                    start_process):
    """SIFT takes longer than the 20 Hz camera's frame period: at the bag's times it drops."""
    import shutil

    import rclpy
    from rclpy.qos import ReliabilityPolicy

    from feature_localizer.io.bag_reader import BagReader
    from feature_localizer.io.dataset import load_dataset
    from feature_localizer.msg import FrameStatistics

    folder = load_dataset(small_dataset)
    with BagReader(folder.bag) as bag:
        frames = sum(1 for _ in bag.messages([folder.image_topic]))
    node = rclpy.create_node('paced_replay_test', context=ros_context)
    stats = []
    node.create_subscription(FrameStatistics, '/picture_align_node/stats', stats.append, 100)
    graph = start_process(shutil.which('feature-localizer'), 'launch', 'picture_align',
                          '--dataset', small_dataset, '--paced', '--set',
                          'picture_align_node:algorithm=SIFT', '--set',
                          'bag_replay_node:pace_ahead=1', '--linger', '2')

    def frames_taken_reliably():
        return [info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                for info in node.get_subscriptions_info_by_topic(folder.image_topic)] == [True]

    # a best-effort subscriber can lose a frame for good (one in 61, on a busy machine)
    assert spin_until([node], frames_taken_reliably, 60), graph.log()
    # the counters are cumulative: the last report says what the node did with every frame
    assert spin_until([node], lambda: stats and stats[-1].frames_processed == frames, 300), (
        f'{len(stats)} reports\n{graph.log()}')
    assert graph.wait(60) == 0, graph.log()
    node.destroy_node()
    assert stats[-1].frames_dropped == 0
    assert 'frames not reported' not in graph.output()[1]
    assert 'best-effort subscriber' not in graph.output()[1]


@pytest.mark.parametrize('undistort_in_process', [True, False])
@pytest.mark.parametrize('graph', ['picture_align', 'evaluator'])
def test_a_paced_graph_takes_its_frames_reliably(small_dataset, graph, undistort_in_process):
    """Reliable frames, and the localizing node keeps as many waiting as the replay sends ahead."""
    from feature_localizer.graphs import graph_nodes, PACED_FRAMES_AHEAD

    plain = {spec.executable: spec for spec in graph_nodes(graph, small_dataset,
                                                           undistort_in_process)}
    paced = {spec.executable: spec for spec in graph_nodes(graph, small_dataset,
                                                           undistort_in_process, paced=True)}
    localizing = ('picture_align_node' if graph == 'picture_align'
                  else 'extractor_descriptor_evaluator_node')
    frames_in = {localizing} if undistort_in_process else {localizing, 'image_undistort_node'}
    assert paced.keys() == plain.keys() and frames_in <= paced.keys()
    assert paced['bag_replay_node'].parameters['pace_topic'] == f'/{localizing}/stats'
    assert 'pace_topic' not in plain['bag_replay_node'].parameters
    for name, spec in paced.items():
        changed = {key: value for key, value in spec.parameters.items()
                   if plain[name].parameters.get(key) != value}
        ahead = str(PACED_FRAMES_AHEAD)
        expected = ({'image_reliability': 'reliable', 'frame_queue': ahead} if name == localizing
                    else {'image_reliability': 'reliable'} if name in frames_in
                    else {'pace_topic': f'/{localizing}/stats', 'pace_ahead': ahead}
                    if name == 'bag_replay_node' else {})
        assert changed == expected, name
        assert spec.remappings == plain[name].remappings


@pytest.mark.parametrize(('arguments', 'complaint'), [
    (['-p', 'dataset:=/nonexistent/dataset'], '/nonexistent/dataset: not a dataset folder'),
    (['-p', 'algorithm:=HARRIS'], "unknown feature algorithm 'HARRIS'"),
    ([], 'give dataset, or all of map_image, map_camchain and map_pose'),
    (['-p', 'covariance_calibration:=/nonexistent/calibration.yaml'],
     "parameter 'covariance_calibration': /nonexistent/calibration.yaml: cannot read"),
    (['-p', 'integrity_checks:=3'], "parameter 'integrity_checks': must be a boolean"),
    (['-p', 'mode:=orbit'], "parameter 'mode': unknown mode 'orbit'; known: frame, flight"),
    (['-p', 'initial_pose:=[1.0, 2.0]'],
     "parameter 'initial_pose': must be [] or [x, y, z, yaw], got 2 numbers"),
    (['-p', 'initial_pose:=[1.0, 2.0, -5.0, 0.0]'],
     "parameter 'initial_pose': the prior puts the camera at height -5 m"),
])
def test_picture_align_node_refuses_bad_start_up_input_with_one_clear_line(
        small_dataset, start_process, arguments, complaint):
    if arguments and not arguments[1].startswith('dataset'):
        arguments = ['-p', f'dataset:={small_dataset}', *arguments]
    node = start_process(installed_executable('picture_align_node'), '--ros-args', *arguments)
    assert node.wait(60) == 1
    assert complaint in node.output()[1], node.log()
    assert 'Traceback' not in node.output()[1]


@pytest.mark.parametrize(('value', 'complaint'), [
    ('[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]', 'must be [] or [x, y, z, qx, qy, qz, qw], got 6'),
    ('[0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 2.0]', '[0.0, 0.0, 0.0, 2.0] has norm 2, not 1'),
    ("['a']", 'must be a list of numbers'),
])
def test_evaluator_refuses_a_broken_camera_mount(small_dataset, start_process, value,
                                                 complaint):
    node = start_process(installed_executable('extractor_descriptor_evaluator_node'),
                         '--ros-args', '-p', f'dataset:={small_dataset}', '-p',
                         f'T_body_cam:={value}')
    assert node.wait(60) == 1
    assert "parameter 'T_body_cam': " in node.output()[1], node.log()
    assert complaint in node.output()[1], node.log()


def test_missing_map_image_is_named(small_dataset, tmp_path, start_process):
    import shutil

    broken = tmp_path / 'broken'
    shutil.copytree(small_dataset, broken)
    (broken / 'map.png').unlink()
    node = start_process(installed_executable('extractor_descriptor_evaluator_node'),
                         '--ros-args', '-p', f'dataset:={broken}')
    assert node.wait(60) == 1
    assert f'{broken}/map.png: missing or not an image' in node.output()[1]


def test_ctrl_c_on_the_launcher_stops_every_node_cleanly(small_dataset, ros_context,
                                                          spin_until, start_process):
    import shutil

    import rclpy

    from feature_localizer.msg import FrameStatistics

    node = rclpy.create_node('launcher_test', context=ros_context)
    stats = []
    node.create_subscription(FrameStatistics, '/picture_align_node/stats', stats.append, 10)
    graph = start_process(shutil.which('feature-localizer'), 'launch', 'picture_align',
                          '--dataset', small_dataset, '--keep-running', '--set',
                          'bag_replay_node:loop=true')
    assert spin_until([node], lambda: len(stats) >= 3, 90), graph.log()
    children = child_pids(graph.process.pid)
    assert len(children) == 2  # the replay, and picture_align undistorting in-process
    assert graph.interrupt(60) == 0, graph.log()
    node.destroy_node()
    assert 'interrupted (SIGINT), every node stopped' in graph.output()[0]
    assert not [pid for pid in children if Path(f'/proc/{pid}').exists()]
    assert 'Traceback' not in graph.output()[1]


@pytest.mark.parametrize('executor', ['events', 'single'])
def test_a_node_that_crashes_in_native_code_names_where_its_threads_were(
        small_dataset, ros_context, spin_until, start_process, monkeypatch, executor):
    import signal

    import rclpy

    monkeypatch.setenv('FEATURE_LOCALIZER_EXECUTOR', executor)
    node = rclpy.create_node('crash_test', context=ros_context)
    aligner = start_process(installed_executable('picture_align_node'), '--ros-args', '-p',
                            f'dataset:={small_dataset}')
    assert spin_until([node], lambda: 'picture_align_node' in node.get_node_names(), 60), (
        aligner.log())
    aligner.process.send_signal(signal.SIGSEGV)  # what a fault in OpenCV or DDS raises
    assert aligner.wait(30) == -signal.SIGSEGV
    node.destroy_node()
    err = aligner.output()[1]
    assert 'Fatal Python error: Segmentation fault' in err, err
    assert 'node_runner.py' in err  # the main thread's stack, where it was spinning
