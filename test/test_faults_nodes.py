"""Faults on running nodes, as real processes over DDS: bad messages, bad parameters, signals.

Each test is a row of the fault table in docs/reliability.md. The nodes are the installed
executables; the test talks to them through topics, the parameter services and signals, and
reads their output only once they have ended (then it is complete).
"""

from __future__ import annotations

from contextlib import contextmanager
import math
import os
from pathlib import Path
import shutil
import signal
import time

from conftest import child_pids, installed_executable, parameter_client
import pytest

from feature_localizer.core.undistortion import Undistorter
from feature_localizer.io.bag_reader import BagReader
from feature_localizer.io.dataset import load_dataset
from feature_localizer.io.image_messages import to_opencv
from feature_localizer.io.pose_messages import stamp_seconds

pytestmark = pytest.mark.ros  # needs ROS 2 and the colcon build

EVALUATOR = 'extractor_descriptor_evaluator_node'
#: How often a frame the evaluator has not processed yet is sent again (s).
RESEND_S = 1.0
#: How often ground truth that trickles behind the frames sends a sample (s).
TRUTH_TRICKLE_S = 0.5


@pytest.fixture(scope='module')
def hover(rendered_flight) -> Path:
    """2 s of hover_rotate (41 frames)."""
    return rendered_flight('hover_rotate', 2.0)


def skips_reported(diagnostics, node: str, kind: str) -> int:
    """The newest count of skips of ``kind`` that ``node`` reported on /diagnostics."""
    for array in reversed(diagnostics):
        for status in array.status:
            if status.hardware_id != node:
                continue
            for pair in status.values:
                if pair.key == f'skipped ({kind})':
                    return int(pair.value)
            return 0
    return 0


def stamp_of(msg) -> float:
    return stamp_seconds(msg.header)


def every_frame_has_its_error(stamps, errors) -> bool:
    """Whether each frame stamped in ``stamps`` has had a `LocalizationError` in ``errors``.

    Not a count: a frame sent again before the evaluator had seen it may have two.
    """
    return {round(s, 6) for s in stamps} <= {round(stamp_of(e), 6) for e in errors}


class FlightFeed:
    """Publishes a dataset's undistorted frames and ground truth as the graph would."""

    def __init__(self, node, dataset: Path) -> None:
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import CameraInfo, Image

        from feature_localizer.nodes.qos import GROUND_TRUTH_QOS
        from feature_localizer.nodes.readiness import AnnouncedNodes

        folder = load_dataset(dataset)
        undistorter = Undistorter(folder.camera)
        self.model = undistorter.output
        with BagReader(folder.bag) as bag:
            self.frames = [(item.message.header, undistorter.undistort_image(
                to_opencv(item.message))) for item in bag.messages([folder.image_topic])]
        track = folder.ground_truth().track
        self.truth = list(zip(track.stamps, [track.interpolate(t) for t in track.stamps],
                              strict=True))
        self.images = node.create_publisher(Image, '/cam0/image_rect', 10)
        self.infos = node.create_publisher(CameraInfo, '/cam0/camera_info_rect', 10)
        self.poses = node.create_publisher(PoseStamped, '/mav/pose_ground_truth',
                                           GROUND_TRUTH_QOS)
        self._announced = AnnouncedNodes(node)
        self._outputs: list = []

    def listen(self, subscription):
        """Count the test's ``subscription`` to an evaluator output among the links; return it."""
        self._outputs.append(subscription)
        return subscription

    def matched(self) -> bool:
        """Whether each link to the evaluator is matched on both sides, and back.

        This feed's publishers see the evaluator's subscriptions, and the evaluator has said
        that its subscriptions see them (`readiness`): on a busy machine the two sides are
        seconds apart, and a frame sent before the second was lost. The test's subscriptions
        to the evaluator's outputs (`listen`) see its publishers too, or what it publishes
        first may be lost on the way back.
        """
        return (all(p.get_subscription_count() > 0 for p in (self.images, self.infos, self.poses))
                and all(s.get_publisher_count() > 0 for s in self._outputs)
                and not self._announced.missing([f'/{EVALUATOR}']))

    def frame(self, index: int, shift_s: float = 0.0) -> float:
        """Publish frame ``index`` (its stamp moved by ``shift_s``); return its stamp."""
        from std_msgs.msg import Header

        from feature_localizer.nodes.conversions import image_message, model_to_camera_info

        header, pixels = self.frames[index]
        stamp = header.stamp.sec + header.stamp.nanosec * 1e-9 + shift_s
        out = Header(frame_id='cam0')
        out.stamp.sec, out.stamp.nanosec = int(stamp // 1), round(stamp % 1 * 1e9)
        self.infos.publish(model_to_camera_info(self.model, out))
        self.images.publish(image_message(pixels, 'mono8', out))
        return out.stamp.sec + out.stamp.nanosec * 1e-9

    def pose(self, stamp: float, T, broken: str | None = None) -> None:
        """Publish one ground-truth pose, broken on purpose if ``broken`` says how."""
        from geometry_msgs.msg import PoseStamped

        from feature_localizer.nodes.conversions import rigid_to_pose

        msg = PoseStamped()
        msg.header.frame_id = 'world'
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp // 1), round(stamp % 1 * 1e9)
        msg.pose = rigid_to_pose(T)
        if broken == 'nan':
            msg.pose.position.x = math.nan
        elif broken == 'zero':
            q = msg.pose.orientation
            q.x = q.y = q.z = q.w = 0.0
        self.poses.publish(msg)

    def ground_truth(self, shift_s: float = 0.0, extra=()) -> None:
        """Publish the whole ground truth; ``extra`` = {sample index: 'nan'|'zero'|'ahead'}."""
        extra = dict(extra)
        for index, (stamp, T) in enumerate(self.truth):
            kind = extra.get(index)
            if kind == 'ahead':
                self.pose(stamp + shift_s + 1e6, T)
            elif kind is not None:
                self.pose(stamp + shift_s, T, kind)
            self.pose(stamp + shift_s, T)


def test_the_evaluator_waits_for_late_truth_survives_broken_truth_and_clock_jumps(
        hover, ros_context, spin_until, start_process, tmp_path):
    """Ground truth after its frames, NaN and zero quaternions, a sample 10⁶ s ahead, a jump back.

    Before: the evaluator (and the visualisation node) died on the broken poses; frames whose
    truth came later got no error; after the sample ahead every later truth was ignored, and a
    time line that restarted lower never got truth again.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy

    from feature_localizer.msg import FrameStatistics, LocalizationError

    node = rclpy.create_node('evaluator_faults', context=ros_context)
    stats, errors, diagnostics = [], [], []
    feed = FlightFeed(node, hover)
    feed.listen(node.create_subscription(FrameStatistics, f'/{EVALUATOR}/stats', stats.append,
                                         100))
    feed.listen(node.create_subscription(LocalizationError, f'/{EVALUATOR}/error',
                                         errors.append, 100))
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 100)
    csv_path = tmp_path / 'rows.csv'
    evaluator = start_process(
        installed_executable(EVALUATOR), '--ros-args', '-p', f'dataset:={hover}',
        '-p', f'results_csv:={csv_path}', '-p', 'truth_wait:=120', '-r',
        'image_rect:=/cam0/image_rect', '-r', 'camera_info_rect:=/cam0/camera_info_rect')
    visualisation = start_process(
        installed_executable('camera_visualisation_node'), '--ros-args', '-p',
        f'dataset:={hover}', '-r', f'estimated_pose:=/{EVALUATOR}/pose')
    assert spin_until([node], feed.matched, 60), evaluator.log()

    def send(indices, shift_s=0.0):
        """Publish frames one at a time, each once the one before has been processed.

        The first frame is sent again, once a second, until it is processed: the camera
        model it comes with may reach the evaluator after it. Not at every poll of the wait:
        a 361 KB frame every 50 ms, on a machine too busy for the evaluator to keep up, kept
        it from getting any (1 run in 8 to 16 beside four busy loops).
        """
        stamps = []
        for index in indices:
            seen = {stamp_of(s) for s in stats}
            stamp = feed.frame(index, shift_s)
            stamps.append(stamp)
            resend = not stats
            sent_at = [time.monotonic()]

            def processed(stamp=stamp, seen=seen, resend=resend, index=index, sent_at=sent_at):
                if (resend and stamp not in {stamp_of(s) for s in stats}
                        and time.monotonic() - sent_at[0] >= RESEND_S):
                    feed.frame(index, shift_s)
                    sent_at[0] = time.monotonic()
                return stamp in {stamp_of(s) for s in stats} - seen

            assert spin_until([node], processed, 60), evaluator.log()
        return stamps

    def errors_for(stamps):
        return lambda: every_frame_has_its_error(stamps, errors)

    first = send(range(5))  # no ground truth yet: their errors must wait for it
    assert errors == []
    feed.ground_truth(extra={40: 'nan', 80: 'zero', 120: 'ahead', 160: 'nan'})
    assert spin_until([node], errors_for(first), 60), evaluator.log()
    later = send(range(5, 10))
    assert spin_until([node], errors_for(first + later), 60), evaluator.log()
    # the stream goes back 50 s and stays there (as a looping replay's clock would)
    feed.ground_truth(shift_s=-50.0)
    restarted = send(range(10, 15), shift_s=-50.0)
    assert spin_until([node], errors_for(first + later + restarted), 60), evaluator.log()
    assert spin_until([node], lambda: skips_reported(
        diagnostics, EVALUATOR, 'broken ground-truth pose') >= 3, 30)
    # the visualisation decodes only the newest ground truth, at its next tick: make the newest
    # a broken one (again, until one of its ticks has seen it)
    stamp, T = feed.truth[-1]

    def broken_seen_by_visualisation():
        feed.pose(stamp - 50.0 + 0.001, T, 'zero')
        return skips_reported(diagnostics, 'camera_visualisation_node', 'broken pose') >= 1

    assert spin_until([node], broken_seen_by_visualisation, 30), visualisation.log()
    assert evaluator.process.poll() is None and visualisation.process.poll() is None
    assert evaluator.interrupt() == 0 and visualisation.interrupt() == 0
    node.destroy_node()

    assert sorted({stamp_of(e) for e in errors}) == pytest.approx(first + later + restarted)
    assert max(e.position_rel_height for e in errors) < 0.01
    rows = csv_path.read_text().splitlines()
    assert {round(float(row.split(',')[0]), 6) for row in rows[1:]} == {
        round(s, 6) for s in first + later + restarted}
    assert not any(',nan,' in row for row in rows[1:])  # every frame had its truth
    log = evaluator.output()[1]
    assert 'discarded 1 ground-truth sample(s) stamped +1000000.0' in log
    assert 'ground-truth time jumped back by 5' in log and 'restarted on the new' in log
    assert 'skipped (broken ground-truth pose)' in log
    for process in (evaluator, visualisation):
        assert 'Traceback' not in process.output()[1], process.output()[1]


def test_the_evaluator_waits_for_truth_that_keeps_coming_behind_its_frames(
        hover, ros_context, spin_until, start_process):
    """Ground truth flowing all along, but seconds behind the frames (as on a busy machine).

    Before: a frame's error went out without its truth ``truth_wait`` after the frame, though
    the truth was on its way.
    """
    import rclpy

    from feature_localizer.msg import FrameStatistics, LocalizationError

    node = rclpy.create_node('evaluator_truth_behind', context=ros_context)
    stats, errors = [], []
    feed = FlightFeed(node, hover)
    feed.listen(node.create_subscription(FrameStatistics, f'/{EVALUATOR}/stats', stats.append,
                                         100))
    feed.listen(node.create_subscription(LocalizationError, f'/{EVALUATOR}/error',
                                         errors.append, 100))
    evaluator = start_process(
        installed_executable(EVALUATOR), '--ros-args', '-p', f'dataset:={hover}',
        '-p', 'truth_wait:=1.5', '-r', 'image_rect:=/cam0/image_rect',
        '-r', 'camera_info_rect:=/cam0/camera_info_rect')
    assert spin_until([node], feed.matched, 60), evaluator.log()
    first_frame = stamp_seconds(feed.frames[20][0])
    samples = iter(feed.truth)
    for _ in range(12):  # the first 0.1 s: the truth has begun to flow
        feed.pose(*next(samples))
    truth_sent = [time.monotonic()]

    def keep_truth_flowing() -> None:
        """One more sample every `TRUTH_TRICKLE_S`, behind the frames all the same.

        Slow, but never silent for ``truth_wait``: on a loaded machine the frames below take
        seconds, and truth silent that long means lost truth (the frame goes out without it).
        """
        if time.monotonic() - truth_sent[0] >= TRUTH_TRICKLE_S:
            sample = next(samples)
            assert sample[0] < first_frame, 'the trickle has caught up with the frames'
            feed.pose(*sample)
            truth_sent[0] = time.monotonic()

    stamps = []
    for index in range(20, 25):  # 1.0-1.2 s into the flight
        stamp = feed.frame(index)
        stamps.append(stamp)
        sent_at = [time.monotonic()]

        def processed(stamp=stamp, index=index, sent_at=sent_at) -> bool:
            keep_truth_flowing()
            if (stamp not in {stamp_of(s) for s in stats}
                    and time.monotonic() - sent_at[0] >= RESEND_S):
                feed.frame(index)  # again: the camera model may have come after it
                sent_at[0] = time.monotonic()
            return stamp in {stamp_of(s) for s in stats}

        assert spin_until([node], processed, 60), evaluator.log()

    def dribbled() -> bool:
        """Send the next ground-truth sample (one per spin: 120 of them take seconds)."""
        sample = next(samples, None)
        if sample is not None:
            feed.pose(*sample)
        return every_frame_has_its_error(stamps, errors)

    assert spin_until([node], dribbled, 120), evaluator.log()
    assert sorted({stamp_of(e) for e in errors}) == pytest.approx(stamps)
    assert max(e.position_rel_height for e in errors) < 0.01
    assert evaluator.interrupt() == 0
    assert 'localized without ground truth' not in evaluator.output()[1]


class HeldLock:
    """Holds a lock on a thread of its own, as a node's worker does through a frame.

    Until `release`, or for at most ``limit_s`` (code that waits for the lock then goes on, and
    the test fails rather than hangs).
    """

    def __init__(self, lock, limit_s: float) -> None:
        import threading

        self._lock, self._release = lock, threading.Event()
        acquired = threading.Event()
        self._thread = threading.Thread(target=self._hold, args=(limit_s, acquired))
        self._thread.start()
        assert acquired.wait(10), 'the lock was not free'

    def _hold(self, limit_s: float, acquired) -> None:
        with self._lock:
            acquired.set()
            self._release.wait(limit_s)

    @property
    def held(self) -> bool:
        """Whether the lock is still held (neither released nor past the limit)."""
        return self._thread.is_alive()

    def release(self) -> None:
        """Let go of the lock (the frame is done)."""
        self._release.set()
        self._thread.join()


@contextmanager
def evaluator_in_this_process(dataset: Path, ros_context, *parameters):
    """An evaluator built in this process, spun by an executor of its own, as when it runs.

    It takes ``/cam0/image_rect`` and ``/cam0/camera_info_rect`` (`FlightFeed`); ``parameters``
    (rclpy ``Parameter``) override its defaults. Stopped and destroyed after the block.
    """
    import threading

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from feature_localizer.nodes.extractor_descriptor_evaluator_node import (
        ExtractorDescriptorEvaluatorNode,
    )

    evaluator = ExtractorDescriptorEvaluatorNode(
        context=ros_context,
        parameter_overrides=[Parameter('dataset', value=str(dataset)), *parameters],
        cli_args=['--ros-args', '-r', 'image_rect:=/cam0/image_rect',
                  '-r', 'camera_info_rect:=/cam0/camera_info_rect'])
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(evaluator)
    spinning = threading.Thread(target=executor.spin, daemon=True)
    spinning.start()
    try:
        yield evaluator
    finally:
        executor.shutdown()
        spinning.join()
        evaluator.destroy_node()


def fed_and_heard(node, dataset: Path, spin_until):
    """A `FlightFeed` to the evaluator and its ``~/stats`` as they come, once all are matched."""
    from feature_localizer.msg import FrameStatistics

    stats: list = []
    feed = FlightFeed(node, dataset)
    feed.listen(node.create_subscription(FrameStatistics, f'/{EVALUATOR}/stats', stats.append,
                                         100))
    assert spin_until([node], feed.matched, 60)
    return feed, stats


@pytest.mark.parametrize(('frame_queue', 'taken'), [(1, [1, 4]), (2, [1, 3, 4])])
def test_frames_beyond_the_mailbox_replace_the_oldest_and_are_counted(
        hover, ros_context, spin_until, frame_queue, taken):
    """``frame_queue`` frames wait for a busy worker; each newer one replaces the oldest.

    A paced graph keeps as many as its replay sends ahead (`graphs.PACED_FRAMES_AHEAD`): with
    one, a paced composed graph dropped every other frame of a bag from its 18th on.
    """
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Header

    from feature_localizer.nodes.conversions import model_to_camera_info

    with evaluator_in_this_process(hover, ros_context,
                                   Parameter('frame_queue', value=frame_queue)) as evaluator:
        node = rclpy.create_node('mailbox_feed', context=ros_context)
        feed, stats = fed_and_heard(node, hover, spin_until)
        # the camera model first, then frame 0 as usual: the localizer is built
        feed.infos.publish(model_to_camera_info(feed.model, Header(frame_id='cam0')))
        assert spin_until([node], lambda: evaluator._model_heard is not None, 30)
        feed.frame(0)
        assert spin_until([node], lambda: len(stats) == 1, 60)
        first = len(stats)
        heard = evaluator.health.counter('frames in')
        busy = HeldLock(evaluator._lock, limit_s=60)
        stamps = {1: feed.frame(1)}
        # the worker has taken frame 1 and waits for the lock, as through a long frame
        assert spin_until([node], lambda: evaluator.health.counter('frames in') == heard + 1
                          and not evaluator._mailbox, 30)
        stamps.update({i: feed.frame(i) for i in (2, 3, 4)})
        assert spin_until([node], lambda: evaluator.health.counter('frames in') == heard + 4, 30)
        assert busy.held
        busy.release()
        assert spin_until([node], lambda: len(stats) >= first + len(taken), 60)
        got = [s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in stats[first:]]
        assert got == pytest.approx([stamps[i] for i in taken])
        assert evaluator.health.counter('frames dropped') == 3 - frame_queue
        node.destroy_node()


def test_the_evaluator_takes_truth_camera_models_and_parameters_while_a_frame_is_localized(
        hover, ros_context, spin_until):
    """The evaluator, in this process, its worker's lock held as through a long frame.

    Before: a camera model coming in waited for the frame being localized, and with it the
    node's whole executor: on a busy machine, the ground truth fell 9 s behind the frames and
    1 of 28 localized frames got its error (a CI failure of test_node_graph).
    """
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Header

    from feature_localizer.nodes.conversions import model_to_camera_info

    with evaluator_in_this_process(hover, ros_context) as evaluator:
        node = rclpy.create_node('evaluator_feed', context=ros_context)
        feed, stats = fed_and_heard(node, hover, spin_until)
        client = parameter_client(node, EVALUATOR, spin_until)
        busy = HeldLock(evaluator._lock, limit_s=60)
        reply = client.set_parameters([Parameter('algorithm', value='AKAZE')])
        samples = iter(feed.truth)

        def truth_taken() -> bool:
            """Send a camera model and the next ground truth; whether all came in."""
            feed.infos.publish(model_to_camera_info(feed.model, Header(frame_id='cam0')))
            sample = next(samples, None)
            if sample is not None:
                feed.pose(*sample)
            return len(evaluator.truth) >= 100 and reply.done()

        assert spin_until([node], truth_taken, 60)
        assert busy.held, 'the executor waited for the frame being localized'
        assert reply.result().results[0].successful
        busy.release()

        def processed_with_akaze() -> bool:
            """Send frame 0 (again: its camera model may come after it); whether AKAZE ran."""
            feed.frame(0)
            return any(s.algorithm == 'AKAZE' for s in stats)

        # the worker takes the new camera model and algorithm with its next frame
        assert spin_until([node], processed_with_akaze, 60)


# --- parameters: one path at start-up and live ---------------------------------------------

START_UP_REFUSALS = [
    ('picture_align_node', ['ratio:=2.0'], "parameter 'ratio': must be in [0.0, 1.0], got 2.0"),
    ('picture_align_node', ['ratio:=0.0'], "parameter 'ratio': must be in (0, 1], got 0.0"),
    ('picture_align_node', ['ratio:=-1.0'], "parameter 'ratio': must be in [0.0, 1.0]"),
    ('picture_align_node', ["algorithm:=''"], "parameter 'algorithm': unknown feature "
                                              "algorithm ''"),
    ('picture_align_node', ['max_features:=-5'], "parameter 'max_features': must be in"),
    ('picture_align_node', ['ration:=0.8'], "parameter 'ration': picture_align_node has no "
                                            'such parameter'),
    (EVALUATOR, ['results_csv:=/proc/no/rows.csv'], "parameter 'results_csv': cannot write"),
    ('bag_replay_node', ['wait_for_topics:=true'], "parameter 'wait_for_topics': must be a "
                                                   'list of strings'),
    ('bag_replay_node', ['start_offset:=-1.0'],
     "parameter 'start_offset': must be ≥ 0.0, got -1.0"),
    ('bag_replay_node', ['rate:=.inf'], "parameter 'rate': must be in [0.0, 1000.0]"),
    ('bag_replay_node', ['start_offset:=100.0'], "parameter 'start_offset': 100 s is beyond "
                                                 'the end of'),
    ('image_undistort_node', ['alpha:=2'], "parameter 'alpha': must be in [0.0, 1.0], got 2"),
    ('image_undistort_node', ['policy:=stretch'], "parameter 'policy': 'stretch' is not one"),
    ('camera_visualisation_node', ['path_length:=-1'], "parameter 'path_length': must be in"),
    ('position_rotation_transform_node', ['input_type:=Odometry'],
     "parameter 'input_type': 'Odometry' is not one of PoseStamped, TransformStamped"),
]


@pytest.mark.parametrize(('executable', 'values', 'complaint'), START_UP_REFUSALS)
def test_a_bad_start_up_value_ends_the_node_with_one_line_naming_it(
        hover, start_process, executable, values, complaint):
    """Before: accepted (then every frame skipped, exit 0) or an rclpy exception traceback."""
    given = {'picture_align_node': f'dataset:={hover}', EVALUATOR: f'dataset:={hover}',
             'bag_replay_node': f'bag:={hover}', 'camera_visualisation_node':
             f'dataset:={hover}', 'position_rotation_transform_node':
             f"transform_file:={hover / 'mocap.yaml'}", 'image_undistort_node': 'camera:=cam0'}
    arguments = ['-p', given[executable]]
    for value in values:
        arguments += ['-p', value]
    process = start_process(installed_executable(executable), '--ros-args', *arguments)
    assert process.wait(60) == 1, process.log()
    stderr = process.output()[1]
    assert complaint in stderr, stderr
    assert 'Traceback' not in stderr, stderr
    assert [line for line in stderr.splitlines() if line.startswith('[FATAL]')] == [
        next(line for line in stderr.splitlines() if complaint in line)]


def test_a_malformed_parameter_file_is_one_line(tmp_path, start_process):
    params = tmp_path / 'params.yaml'
    params.write_text('picture_align_node:\n  ros__parameters:\n    ratio: [0.5\n')
    process = start_process(installed_executable('picture_align_node'), '--ros-args',
                            '--params-file', params)
    assert process.wait(60) == 1
    stderr = process.output()[1]
    assert '[picture_align_node]: cannot start:' in stderr and str(params) in stderr, stderr
    assert 'Traceback' not in stderr


def test_integers_for_floats_are_taken_and_live_values_pass_the_same_checks(
        hover, ros_context, spin_until, start_process):
    """``ratio:=1`` (how ROS users write it) is the float 1.0; live values meet the same rules."""
    import rclpy
    from rclpy.parameter import Parameter

    align = start_process(installed_executable('picture_align_node'), '--ros-args', '-p',
                          f'dataset:={hover}', '-p', 'ratio:=1')
    replay = start_process(installed_executable('bag_replay_node'), '--ros-args', '-p',
                           f'bag:={hover}', '-p', 'loop:=true', '-p', 'publish_clock:=false')
    node = rclpy.create_node('parameter_faults', context=ros_context)

    def call(client, future_of):
        future = future_of(client)
        assert spin_until([node], future.done, 30)
        return future.result()

    align_client = parameter_client(node, 'picture_align_node', spin_until)
    replay_client = parameter_client(node, 'bag_replay_node', spin_until)
    ratio = call(align_client, lambda c: c.get_parameters(['ratio'])).values[0]
    assert ratio.type == Parameter.Type.DOUBLE.value and ratio.double_value == 1.0

    def set_value(client, name, value):
        return call(client, lambda c: c.set_parameters([Parameter(name, value=value)]))\
            .results[0]

    assert set_value(align_client, 'ratio', 1).successful  # an integer, live
    refused = set_value(align_client, 'ratio', 0.0)
    assert not refused.successful and 'ratio must be in (0, 1], got 0.0' in refused.reason
    refused = set_value(align_client, 'algorithm', 'HARRIS')
    assert not refused.successful and "unknown feature algorithm 'HARRIS'" in refused.reason
    for value in (math.inf, 0.0, -2.0):
        assert not set_value(replay_client, 'rate', value).successful, value
    assert set_value(replay_client, 'rate', 3).successful
    assert not set_value(replay_client, 'bag', '/elsewhere').successful  # read-only
    assert align.process.poll() is None and replay.process.poll() is None
    assert align.interrupt() == 0 and replay.interrupt() == 0
    node.destroy_node()


# --- inputs that are wrong, and inputs that stop -------------------------------------------

def test_a_camera_info_with_nan_is_skipped_and_counted(ros_context, spin_until, start_process):
    """Before: a CameraInfo with NaN in K was taken as the camera model."""
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from sensor_msgs.msg import CameraInfo, Image

    undistort = start_process(installed_executable('image_undistort_node'))
    node = rclpy.create_node('camera_info_faults', context=ros_context)
    diagnostics, rectified = [], []
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 100)
    node.create_subscription(Image, 'image_rect', rectified.append, 10)
    infos = node.create_publisher(CameraInfo, 'camera_info', 10)
    images = node.create_publisher(Image, 'image_raw', 10)
    assert spin_until([node], lambda: infos.get_subscription_count() > 0
                      and images.get_subscription_count() > 0, 60)
    info = CameraInfo(width=16, height=12, distortion_model='plumb_bob',
                      k=[math.nan, 0, 8, 0, 10, 6, 0, 0, 1], d=[0.1, 0, 0, 0, 0])
    frame = Image(width=16, height=12, encoding='mono8', step=16, data=bytes(192))

    def publish_and_count():
        infos.publish(info)
        images.publish(frame)
        return (skips_reported(diagnostics, 'image_undistort_node', 'unusable camera_info') > 0
                and skips_reported(diagnostics, 'image_undistort_node',
                                   'no camera model yet') > 0)

    assert spin_until([node], publish_and_count, 60)
    assert rectified == [] and undistort.process.poll() is None
    assert undistort.interrupt() == 0
    node.destroy_node()
    assert 'the camera matrix must be 3×3 and finite' in undistort.output()[1]


def test_undecodable_frames_are_skipped_and_counted_and_good_ones_go_on(
        hover, ros_context, spin_until, start_process):
    """A frame whose data is cut short or whose encoding is unknown is a counted skip."""
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from sensor_msgs.msg import Image

    undistort = start_process(installed_executable('image_undistort_node'), '--ros-args', '-p',
                              f"camchain_file:={hover / 'camchain.yaml'}")
    node = rclpy.create_node('frame_faults', context=ros_context)
    diagnostics, rectified = [], []
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 100)
    node.create_subscription(Image, 'image_rect', rectified.append, 10)
    images = node.create_publisher(Image, 'image_raw', 10)
    assert spin_until([node], lambda: images.get_subscription_count() > 0, 60)
    width, height = load_dataset(hover).camera.size
    short = Image(width=width, height=height, encoding='mono8', step=width, data=bytes(100))
    strange = Image(width=width, height=height, encoding='yuv-unknown', step=width,
                    data=bytes(width * height))
    good = Image(width=width, height=height, encoding='mono8', step=width,
                 data=bytes(width * height))

    def publish_and_count():
        for frame in (short, strange, good):
            images.publish(frame)
        return (skips_reported(diagnostics, 'image_undistort_node', 'undecodable frame') >= 2
                and len(rectified) > 0)

    assert spin_until([node], publish_and_count, 60)
    assert all(m.width == width for m in rectified) and undistort.process.poll() is None
    assert undistort.interrupt() == 0
    node.destroy_node()
    log = undistort.output()[1]
    assert 'skipped (undecodable frame)' in log and 'Traceback' not in log


def test_a_node_without_input_says_so_on_diagnostics(hover, ros_context, spin_until,
                                                      start_process):
    """Before: a graph that got no frame ran silently and exited 0."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    import rclpy

    align = start_process(installed_executable('picture_align_node'), '--ros-args', '-p',
                          f'dataset:={hover}')
    node = rclpy.create_node('silence_faults', context=ros_context)
    diagnostics = []
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 100)

    def warned():
        return any(s.hardware_id == 'picture_align_node' and s.level == DiagnosticStatus.WARN
                   and 'no frame on image_rect for' in s.message
                   and 'no camera model on camera_info_rect for' in s.message
                   for a in diagnostics for s in a.status)

    assert spin_until([node], warned, 60), align.log()
    assert align.interrupt() == 0
    node.destroy_node()
    assert 'no frame on image_rect for' in align.output()[1]


def test_a_graph_of_compressed_frames_is_localized(hover, ros_context, spin_until,
                                                   start_process, tmp_path):
    """Before: the undistorter subscribed Image only, so such a graph published nothing."""
    from geometry_msgs.msg import PoseStamped

    from feature_localizer.io.bag_writer import BagWriter
    from feature_localizer.io.image_messages import image_to_array

    dataset = tmp_path / 'compressed'
    shutil.copytree(hover, dataset, ignore=shutil.ignore_patterns('bag'))
    with BagReader(hover / 'bag') as source, BagWriter(dataset / 'bag') as bag:
        for item in source.messages():
            message = item.message
            if item.topic == '/cam0/image_raw':
                h = message.header
                message = bag.build.compressed_image(h.stamp.sec * 10**9 + h.stamp.nanosec,
                                                     'cam0', image_to_array(message), 'png')
            bag.write(item.topic, item.timestamp_ns, message)
    # compressed frames are undistorted by image_undistort_node: the graph puts it back
    node, graph, children = running_graph(dataset, ros_context, spin_until, start_process)
    assert any(b'image_undistort_node' in Path(f'/proc/{pid}/cmdline').read_bytes()
               for pid in children)
    poses = []
    node.create_subscription(PoseStamped, f'/{EVALUATOR}/pose', poses.append, 100)
    assert spin_until([node], lambda: len(poses) >= 10, 120), graph.log()
    assert graph.interrupt(60) == 0
    node.destroy_node()
    assert 'Traceback' not in graph.output()[1]


# --- signals ---------------------------------------------------------------------------------

def survivors(pids: list[int]) -> dict[int, str]:
    """What each process still alive of ``pids`` is, its state and where the kernel has it."""
    described = {}
    for pid in filter(alive, pids):
        proc = Path(f'/proc/{pid}')
        try:
            described[pid] = ' | '.join((
                proc.joinpath('cmdline').read_bytes().replace(b'\0', b' ').decode()[:160],
                proc.joinpath('stat').read_text().rsplit(')', 1)[1].split()[0],
                proc.joinpath('wchan').read_text(),
                ', '.join(f'{t.name}:{(t / "stat").read_text().rsplit(")", 1)[1].split()[0]}'
                          for t in (proc / 'task').iterdir())))
        except OSError as err:
            described[pid] = f'gone while looked at ({err})'
    return described


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for its reaper does not)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != 'Z'


def running_graph(dataset, ros_context, spin_until, start_process, *options):
    """Start the evaluator graph on a looping bag; return (test node, launcher, process pids).

    ``options`` go to ``feature-localizer launch``. Composed (its default) it starts two
    processes: the evaluator, and a container with every other node (image_undistort_node
    too, when the frames need it); ``--separate``, one per node (four: the evaluator
    undistorts the frames; five with image_undistort_node).

    Returns once the evaluator has localized frames, i.e. the whole graph works.
    """
    import rclpy

    from feature_localizer.msg import FrameStatistics

    node = rclpy.create_node('launcher_faults', context=ros_context)
    stats = []
    node.create_subscription(FrameStatistics, f'/{EVALUATOR}/stats', stats.append, 10)
    graph = start_process(shutil.which('feature-localizer'), 'launch', 'evaluator',
                          '--dataset', dataset, '--keep-running', '--set',
                          'bag_replay_node:loop=true', *options)
    assert spin_until([node], lambda: len(stats) >= 3, 120), graph.log()
    children = child_pids(graph.process.pid)
    separate = '--separate' in options
    assert len(children) == (4 + ('--undistort-node' in options) if separate else 2)
    return node, graph, children


@pytest.mark.parametrize(('how', 'options'), [
    ('SIGINT', ()), ('SIGTERM', ()), ('SIGHUP', ()), ('Ctrl-C to the group', ()),
    ('SIGKILL', ()), ('SIGTERM', ('--separate',)), ('SIGKILL', ('--separate',))])
def test_the_launcher_never_leaves_a_node_running(hover, ros_context, spin_until,
                                                   start_process, how, options):
    """Before: SIGTERM or SIGKILL orphaned four nodes; Ctrl-C printed tracebacks."""
    node, graph, children = running_graph(hover, ros_context, spin_until, start_process,
                                          *options)
    if how == 'Ctrl-C to the group':
        os.killpg(graph.process.pid, signal.SIGINT)  # what a terminal does
    else:
        graph.process.send_signal(getattr(signal, how))
    status = graph.wait(60)
    assert spin_until([node], lambda: not any(alive(pid) for pid in children), 60), \
        survivors(children)
    node.destroy_node()
    stdout, stderr = graph.output()
    assert 'Traceback' not in stderr and 'context is invalid' not in stderr, stderr
    if how == 'SIGKILL':
        assert status == -signal.SIGKILL
    else:
        assert status == 0
        name = 'SIGINT' if how == 'Ctrl-C to the group' else how
        assert f'interrupted ({name}), every node stopped' in stdout


@pytest.mark.parametrize(('options', 'process'), [
    ((), 'node_container (position_rotation_transform_node, camera_visualisation_node, '
         'bag_replay_node)'),
    (('--separate',), 'position_rotation_transform_node')])
def test_a_node_that_dies_takes_the_graph_down_cleanly(hover, ros_context, spin_until,
                                                      start_process, options, process):
    """A node's process killed outright: the launcher stops the others, exits 1, naming it."""
    node, graph, children = running_graph(hover, ros_context, spin_until, start_process,
                                          *options)
    victim = next(pid for pid in children if Path(f'/proc/{pid}/cmdline').read_bytes()
                  .find(b'position_rotation_transform_node') >= 0)
    os.kill(victim, signal.SIGKILL)
    assert graph.wait(60) == 1
    assert spin_until([node], lambda: not any(alive(pid) for pid in children), 60)
    node.destroy_node()
    stderr = graph.output()[1]
    assert f'graph: {process} exited with status -9, stopping' in stderr, stderr
    assert 'Traceback' not in stderr


def wait_for(condition, timeout_s: float) -> bool:
    """Poll ``condition`` (no ROS involved) until it holds or the deadline passes."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


@pytest.mark.parametrize('executable', [EVALUATOR, 'bag_replay_node'])
def test_a_node_interrupted_while_it_starts_ends_quietly(hover, start_process, executable):
    """Before: exit status 130 and a KeyboardInterrupt traceback."""
    setting = 'bag' if executable == 'bag_replay_node' else 'dataset'
    process = start_process(installed_executable(executable), '--ros-args', '-p',
                            f'{setting}:={hover}')
    maps = Path(f'/proc/{process.process.pid}/maps')

    def loading_rclpy() -> bool:
        """Rclpy's library is mapped: the executable's own code, and its handlers, run."""
        try:
            return '_rclpy_pybind11' in maps.read_text()
        except (FileNotFoundError, ProcessLookupError):
            return process.process.poll() is not None

    assert wait_for(loading_rclpy, 60)
    process.process.send_signal(signal.SIGINT)
    assert process.wait(60) == 0, process.log()
    assert 'Traceback' not in process.output()[1], process.output()[1]


def test_nodes_report_their_health_on_diagnostics_while_a_graph_runs(
        hover, ros_context, spin_until, start_process):
    from diagnostic_msgs.msg import DiagnosticArray

    node, graph, _ = running_graph(hover, ros_context, spin_until, start_process,
                                   '--undistort-node')  # the thesis's whole graph
    reporters: dict[str, dict[str, str]] = {}

    def take(array):
        for status in array.status:
            reporters[status.hardware_id] = {kv.key: kv.value for kv in status.values}

    node.create_subscription(DiagnosticArray, '/diagnostics', take, 100)
    names = {EVALUATOR, 'position_rotation_transform_node', 'camera_visualisation_node',
             'image_undistort_node', 'bag_replay_node'}

    def all_busy():
        return (names <= set(reporters)
                and int(reporters[EVALUATOR].get('frames processed', 0)) >= 3
                and int(reporters['image_undistort_node'].get('frames out', 0)) >= 3
                and int(reporters['position_rotation_transform_node'].get('poses out', 0)) > 0
                and int(reporters['bag_replay_node'].get('messages played', 0)) > 0)

    assert spin_until([node], all_busy, 120), f'{reporters}\n{graph.log()}'
    assert reporters[EVALUATOR]['algorithm'] == 'ORB'
    assert graph.interrupt(60) == 0
    node.destroy_node()
