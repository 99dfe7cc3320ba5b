"""Flight mode in the graph: the evaluator graph as real processes on a replayed envelope descent.

The test node watches ``~/stats``, ``~/pose`` and ``/diagnostics`` of the evaluator while the
bag (frames, mocap, ``/imu``, ``/range``) plays; it sends bad sensor samples and a wrong
``/initialpose``, and switches ``mode`` live. Poses are checked against the bag's ground truth.
"""

from __future__ import annotations

import csv
import itertools
import shutil

from conftest import parameter_client, pose_errors
import numpy as np
import pytest

from feature_localizer.core.flight import FLIGHT_MODES
from feature_localizer.core.tracking import TrackingConfig
from feature_localizer.io.dataset import load_dataset

pytestmark = pytest.mark.ros  # needs ROS 2 and the colcon build

EVALUATOR = 'extractor_descriptor_evaluator_node'


@pytest.fixture(scope='module')
def envelope_dataset(rendered_flight):
    """6 s of the envelope: 416 m → 52 m, 2.25 yaw turns, tilting, with IMU and rangefinder."""
    return rendered_flight('envelope', 6.0)


def counted(diagnostics, key: str) -> int:
    """The evaluator's latest count ``key`` on /diagnostics (0 if none yet)."""
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name == f'/{EVALUATOR}':
                values = {v.key: v.value for v in status.values}
                return int(values.get(key, 0))
    return 0


def skips(diagnostics, kind: str) -> int:
    """The evaluator's latest count of skips of ``kind`` on /diagnostics (0 if none yet)."""
    return counted(diagnostics, f'skipped ({kind})')


def test_evaluator_in_flight_mode_uses_its_track_and_sensors_and_survives_bad_priors(
        envelope_dataset, ros_context, spin_until, start_process, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Imu, Range

    from feature_localizer.msg import FrameStatistics

    node = rclpy.create_node('flight_graph_test', context=ros_context)
    stats, poses, diagnostics = [], [], []
    node.create_subscription(FrameStatistics, f'/{EVALUATOR}/stats', stats.append, 200)
    node.create_subscription(PoseStamped, f'/{EVALUATOR}/pose', poses.append, 200)
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 50)
    imu = node.create_publisher(Imu, '/imu', 10)
    rangefinder = node.create_publisher(Range, '/range', 10)
    initial = node.create_publisher(PoseWithCovarianceStamped, '/initialpose', 10)
    results_csv = tmp_path / 'results.csv'
    graph = start_process(shutil.which('feature-localizer'), 'launch', 'evaluator', '--dataset',
                          envelope_dataset, '--set', f'{EVALUATOR}:mode=flight', '--set',
                          f'{EVALUATOR}:algorithm=AKAZE', '--set', 'bag_replay_node:rate=0.4',
                          '--set', f'{EVALUATOR}:results_csv={results_csv}', '--linger', '3')

    def prior_fixes() -> int:  # detected with a prior, or tracked from such a detection
        return sum(s.mode in ('prior', 'track') and s.localized for s in stats)

    assert spin_until([node], lambda: prior_fixes() >= 5, 120), graph.log()

    # bad sensor samples and a broken initial pose: each a counted skip, nothing else changes
    bad_imu = Imu()
    bad_imu.header.stamp = stats[-1].header.stamp
    bad_imu.orientation.w = 0.0
    bad_range = Range()
    bad_range.header.stamp = stats[-1].header.stamp
    bad_range.range, bad_range.min_range, bad_range.max_range = -1.0, 0.1, 1000.0
    broken = PoseWithCovarianceStamped()
    broken.pose.pose.position.z = 200.0
    broken.pose.pose.orientation.w = 2.0  # not a rotation

    def all_skipped() -> bool:  # sent until the evaluator's subscriptions have taken them
        imu.publish(bad_imu)
        rangefinder.publish(bad_range)
        initial.publish(broken)
        return all(skips(diagnostics, kind) >= 1 for kind in
                   ('unusable imu', 'unusable range', 'unusable initialpose'))

    assert spin_until([node], all_skipped, 60), graph.log()

    # an initial pose far from the truth: its window finds no fix, the localizer drops it and
    # searches the whole map again, never reporting the wrong place
    wrong = PoseWithCovarianceStamped()
    wrong.header.frame_id = 'map'
    wrong.pose.pose.position.x, wrong.pose.pose.position.y = 70.0, -70.0
    wrong.pose.pose.position.z = 150.0
    T_body_cam = load_dataset(envelope_dataset).mocap.T_body_cam
    from feature_localizer.core.prior import nadir_camera_pose

    body = nadir_camera_pose(70.0, -70.0, 150.0) @ T_body_cam.inverse()
    q = body.quat_xyzw
    wrong.pose.pose.position.z = float(body.t[2])
    wrong.pose.pose.orientation.x, wrong.pose.pose.orientation.y = float(q[0]), float(q[1])
    wrong.pose.pose.orientation.z, wrong.pose.pose.orientation.w = float(q[2]), float(q[3])
    seen = len(stats)
    initial.publish(wrong)
    assert spin_until([node], lambda: any(s.prior_source == 'initialpose' or
                                          s.prior_source.startswith('initialpose+')
                                          for s in stats[seen:]), 60)
    wrong_at = next(i for i in range(seen, len(stats))
                    if stats[i].prior_source.startswith('initialpose'))
    assert spin_until([node], lambda: any(s.localized for s in stats[wrong_at + 1:]), 60)
    after = stats[wrong_at:]
    assert not after[0].localized and after[0].check in ('window', 'gate', 'homography',
                                                         'features', 'spread', 'uniqueness',
                                                         'uncertainty', 'covariance')
    # the wrong prior is used once: the next frame searches the whole map, and a fix follows
    assert after[1].mode in ('global', 'lost'), [(s.mode, s.check) for s in after]
    assert next(i for i, s in enumerate(after) if s.localized) <= 10

    # mode: refused when unknown (the old one stays), switched live to frame mode
    client = parameter_client(node, f'/{EVALUATOR}', spin_until)
    refused = client.set_parameters([Parameter('mode', value='orbit')])
    assert spin_until([node], refused.done, 30)
    result = refused.result().results[0]
    assert not result.successful and 'frame, flight' in result.reason
    switched = client.set_parameters([Parameter('mode', value='frame')])
    assert spin_until([node], switched.done, 30) and switched.result().results[0].successful
    assert spin_until([node], lambda: any(s.mode == 'frame' for s in stats), 60)
    assert spin_until([node], lambda: graph.process.poll() is not None, 180), graph.log()
    assert graph.wait() == 0, graph.log()
    node.destroy_node()

    # every processed frame, from the results file (the stats topic may miss the first ones)
    rows = list(csv.DictReader(results_csv.read_text().splitlines()))
    modes = [row['mode'] for row in rows]
    assert modes[0] == 'global'  # no initial pose given: the first frame searched the map
    first_frame = modes.index('frame')
    assert set(modes[:first_frame]) <= set(FLIGHT_MODES)
    assert set(modes[first_frame:]) == {'frame'}
    sources = [row['prior_source'] for row in rows]
    wrong_row = next(i for i, source in enumerate(sources) if source.startswith('initialpose'))
    tracked = [source for source, mode in zip(sources[:wrong_row], modes, strict=False)
               if mode in ('prior', 'track')]
    # the track's prior, its tilt from the bag's IMU, its height from the rangefinder where
    # that is sharper than the track's (a fix's height is often sharper than 1 % of a range),
    # for the frames detected with it and those tracked (their detections in the background)
    assert tracked and all(p.startswith('track+imu') for p in tracked)
    assert any(p == 'track+imu+range' for p in tracked)

    # never confidently wrong; and mostly right, within 2 % of height
    errors = pose_errors(poses, envelope_dataset)
    assert len(errors) >= 10
    assert max(e.position_rel_height for e in errors) < 0.05
    assert max(e.rotation_deg for e in errors) < 5.0
    assert np.mean([e.position_rel_height < 0.02 for e in errors]) >= 0.9


def test_evaluator_undistorting_in_process_tracks_the_frames_between_detections(
        rendered_flight, ros_context, spin_until, start_process, tmp_path):
    """In-process undistortion in flight mode: a pose for almost every frame, all right.

    12 s of hover_rotate (three yaw turns), replayed at half speed, to the evaluator in flight
    mode that takes the raw frames itself (no image_undistort_node); most frames are tracked.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy

    from feature_localizer.core.ground_truth import heading_deg
    from feature_localizer.msg import FrameStatistics

    dataset = rendered_flight('hover_rotate', 12.0)
    track = load_dataset(dataset).ground_truth().track
    start = track.interpolate(track.stamps[0])
    # the take-off pose, roughly, as a MAV knows it: without one (and with neither IMU nor
    # rangefinder, as here) the first fix needs global searches that take ~1 s each
    x, y, z = (float(v) for v in start.t)
    initial = f'[{x + 0.02:.3f}, {y - 0.02:.3f}, {z * 1.05:.3f}, {heading_deg(start) + 5:.1f}]'
    node = rclpy.create_node('in_process_test', context=ros_context)
    stats: list = []
    diagnostics: list = []
    node.create_subscription(FrameStatistics, f'/{EVALUATOR}/stats', stats.append, 500)
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 500)
    results_csv = tmp_path / 'results.csv'
    frames_topic = load_dataset(dataset).image_topic
    graph = start_process(shutil.which('feature-localizer'), 'launch', 'evaluator',
                          '--dataset', dataset,  # undistorted in the evaluator: the default
                          '--set', f'{EVALUATOR}:mode=flight',
                          '--set', f'{EVALUATOR}:initial_pose={initial}',
                          '--set', f'{EVALUATOR}:results_csv={results_csv}',
                          '--set', 'bag_replay_node:rate=0.5',
                          '--set', f"bag_replay_node:wait_for_topics=['{frames_topic}', "
                                   f"'/mav/pose_ground_truth', '/{EVALUATOR}/stats']",
                          '--linger', '3')
    assert spin_until([node], lambda: graph.process.poll() is not None, 240), graph.log()
    assert graph.wait() == 0, graph.log()
    node.destroy_node()
    started = next(line for line in graph.output()[0].splitlines() if ': started ' in line)
    assert EVALUATOR in started and 'image_undistort_node' not in started
    rows = list(csv.DictReader(results_csv.read_text().splitlines()))
    frames = load_dataset(dataset).image_stream().count
    # a frame that came while one was processed replaced it and was counted as dropped (best
    # effort: one lost on the way is neither); on a busy machine 213 of 241 were taken
    dropped = max(s.frames_dropped for s in stats)
    assert 0.5 * frames <= len(rows) <= len(rows) + dropped <= frames, (len(rows), dropped)
    localized = [row for row in rows if row['localized'] == '1']
    assert len(localized) >= 0.9 * len(rows), (len(rows), len(localized), frames)
    tracked = sum(row['mode'] == 'track' for row in rows)
    assert tracked >= 0.5 * len(rows)
    # the track was re-anchored in the background at least every reanchor_every frames, and
    # /diagnostics said so (reported once a second: the last second's may be missing)
    # the track was re-anchored (in the background) at least every reanchor_every tracked
    # frames, and /diagnostics said so; it reports once a second, so the last may be missing
    # (here: 12 re-anchors in a run of 239 tracked frames)
    longest = max(len(list(run)) for mode, run in itertools.groupby(r['mode'] for r in rows)
                  if mode == 'track')
    reanchors = sum(counted(diagnostics, f're-anchors {how}') for how in ('taken', 'failed'))
    due = longest // TrackingConfig().reanchor_every - 1
    assert reanchors >= max(1, due), (longest, reanchors)
    errors = [float(row['position_error_rel_height']) for row in localized]
    errors = [e for e in errors if np.isfinite(e)]  # nan: a frame before the truth came
    assert len(errors) >= 0.8 * len(localized) and max(errors) < 0.02
    # the latency, in wall time from the replay publishing each frame: undistortion here
    timed = [s for s in stats if np.all(np.isfinite(
        [s.latency_ms, s.undistort_ms, s.delivery_ms, s.queue_ms, s.processing_ms]))]
    assert len(timed) >= min(10, len(stats)) > 0, len(timed)
    # one whose replay report came late lacks only what that report gives
    assert all(np.isfinite([s.undistort_ms, s.queue_ms, s.processing_ms]).all() for s in stats)
    for s in timed:
        parts = (s.undistort_ms, s.delivery_ms, s.queue_ms, s.processing_ms)
        assert all(p >= 0 for p in parts[1:]) and s.undistort_ms > 0, parts
        assert s.processing_ms >= s.total_ms  # the pipeline's stages, and decoding
        # the node's undistortion lies inside its processing; the rest adds up
        assert abs(s.delivery_ms + s.queue_ms + s.processing_ms - s.latency_ms) < 0.01
