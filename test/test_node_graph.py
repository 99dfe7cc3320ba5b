"""The evaluator graph as real processes over DDS, replaying a synthetic hover_rotate bag.

One run of `feature-localizer launch evaluator` (five node processes) is watched by a test node:
decomposed homographies and poses arrive and match ground truth, the annotated image shows the
footprint where the footprint topic says, the frustum markers come, and ``algorithm`` is
switched mid-run through the parameter service (refused for an unknown name).
"""

from __future__ import annotations

import csv
from pathlib import Path
import shutil

from conftest import pose_errors
import cv2
import numpy as np
import pytest

from feature_localizer.core.drawing import FOOTPRINT
from feature_localizer.core.ground_truth import pose_error
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.io.dataset import load_dataset
from feature_localizer.io.image_messages import image_to_array

pytestmark = pytest.mark.ros  # needs ROS 2 and the colcon build

REPO = Path(__file__).resolve().parents[1]
ARTIFACTS = REPO / 'test-artifacts'
EVALUATOR = 'extractor_descriptor_evaluator_node'


@pytest.fixture(scope='module')
def hover_dataset(rendered_flight) -> Path:
    """12 s of hover_rotate (241 frames, 120° of yaw)."""
    return rendered_flight('hover_rotate', 12.0)


def feature_localizer_command() -> str:
    command = shutil.which('feature-localizer')
    assert command is not None, 'feature-localizer is not on PATH'
    return command


def stamp_of(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def poses_and_errors_agree(got) -> bool:
    """Whether every pose has its error and every error its pose, from where both are heard.

    This test's subscriptions are matched each in its own time, so the first messages of a
    topic may have gone before it listened.
    """
    pose_stamps = {stamp_of(m) for m in got['pose']}
    error_stamps = {stamp_of(m) for m in got['error']}
    if not pose_stamps or not error_stamps:
        return False
    both = max(min(pose_stamps), min(error_stamps))
    return {s for s in error_stamps if s >= both} == {s for s in pose_stamps if s >= both}


def disagreement(got) -> tuple[list[float], list[float]]:
    """Poses without errors and errors without poses, from where both topics are heard."""
    pose_stamps = {stamp_of(m) for m in got['pose']}
    error_stamps = {stamp_of(m) for m in got['error']}
    both = max(min(pose_stamps, default=0), min(error_stamps, default=0))
    return (sorted(s for s in pose_stamps - error_stamps if s >= both),
            sorted(s for s in error_stamps - pose_stamps if s >= both))


def set_parameter(node, spin_until, name: str, value: str):
    """Set a string parameter of the evaluator through its service; return the result."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = node.create_client(SetParameters, f'/{EVALUATOR}/set_parameters')
    assert spin_until([node], client.service_is_ready)
    request = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value=value))])
    future = client.call_async(request)
    assert spin_until([node], future.done)
    return future.result().results[0]


def annotated_with_footprint(got):
    """The last annotated image whose footprint message has come, or None."""
    footprints = {stamp_of(m) for m in got['footprint']}
    return next((m for m in reversed(got['matches']) if stamp_of(m) in footprints), None)


def test_evaluator_graph_on_a_replayed_bag(hover_dataset, ros_context, spin_until,
                                           start_process, tmp_path):
    from geometry_msgs.msg import PolygonStamped, PoseStamped, PoseWithCovarianceStamped
    from nav_msgs.msg import Odometry
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image
    from visualization_msgs.msg import MarkerArray

    from feature_localizer.msg import DecomposedHomography, FrameStatistics, LocalizationError

    node = rclpy.create_node('graph_test', context=ros_context)
    got: dict[str, list] = {k: [] for k in ('decomposed', 'pose', 'error', 'stats', 'matches',
                                            'footprint', 'frustums', 'camera_cov', 'body_cov',
                                            'body_odometry')}
    subscriptions = [
        (DecomposedHomography, '/decomposed_homography', 'decomposed'),
        (PoseStamped, f'/{EVALUATOR}/pose', 'pose'),
        (LocalizationError, f'/{EVALUATOR}/error', 'error'),
        (FrameStatistics, f'/{EVALUATOR}/stats', 'stats'),
        (Image, f'/{EVALUATOR}/matches', 'matches'),
        (PolygonStamped, f'/{EVALUATOR}/footprint', 'footprint'),
        (MarkerArray, '/camera_visualisation_node/frustums', 'frustums'),
        (PoseWithCovarianceStamped, f'/{EVALUATOR}/pose_with_covariance', 'camera_cov'),
        (PoseWithCovarianceStamped, f'/{EVALUATOR}/body_pose_with_covariance', 'body_cov'),
        (Odometry, f'/{EVALUATOR}/body_odometry', 'body_odometry'),
    ]
    for kind, topic, key in subscriptions:
        # deep queues: a test process slowed by a busy machine must not drop a pose of its own
        qos = qos_profile_sensor_data if key == 'matches' else 1000
        node.create_subscription(kind, topic, got[key].append, qos)
    results_csv = tmp_path / 'results.csv'
    # the thesis's graph, with image_undistort_node (test_flight_nodes: without it). Errors
    # wait for their truth up to a minute of silence, not the default 2 s: beside a graph
    # looping a bag and this suite, the replay's mocap stalled for 2.3 s, two frames' errors
    # went out without their truth, and every pose is to have its error here
    graph = start_process(feature_localizer_command(), 'launch', 'evaluator', '--dataset',
                          hover_dataset, '--set', f'{EVALUATOR}:results_csv={results_csv}',
                          '--set', f'{EVALUATOR}:truth_wait=60.0', '--linger', '3',
                          '--undistort-node')

    # what follows is asserted over the frames the graph got to, however busy the machine: on
    # one beside `make main` 32 of the 241 frames were posed (ORB, then AKAZE), so it waits for
    # 20 poses rather than counting on more
    assert spin_until([node], lambda: len(got['decomposed']) >= 20 and len(got['pose']) >= 20,
                      90), graph.log()
    # ~/matches is best effort (a slow viewer must never stall the node): on a busy machine
    # many of its 1 MB images are lost on the way, so wait, while the bag plays, for one whose
    # footprint has come too
    assert spin_until([node], lambda: annotated_with_footprint(got) is not None, 90), (
        f"matches {len(got['matches'])}, footprints {len(got['footprint'])}\n{graph.log()}")
    refused = set_parameter(node, spin_until, 'algorithm', 'NOT_AN_ALGORITHM')
    assert not refused.successful and 'SIFT' in refused.reason and 'ORB' in refused.reason
    assert set_parameter(node, spin_until, 'algorithm', 'AKAZE').successful
    assert spin_until([node], lambda: any(s.algorithm == 'AKAZE' for s in got['stats']), 60)
    assert spin_until([node], lambda: sum(s.algorithm == 'AKAZE' and s.localized
                                          for s in got['stats']) >= 3, 60)
    # keep taking messages until the bag is played and the graph has ended by itself
    assert spin_until([node], lambda: graph.process.poll() is not None, 120), graph.log()
    assert graph.wait() == 0, graph.log()
    rows = list(csv.DictReader(results_csv.read_text().splitlines()))  # complete: it has ended
    # what the nodes sent last may still be on its way into this test's subscriptions
    assert spin_until([node], lambda: got['stats'] and got['stats'][-1].frames_processed
                      == len(rows) and poses_and_errors_agree(got), 30), (
        f"rows {len(rows)}, processed {got['stats'][-1].frames_processed}, "
        f'disagreement {disagreement(got)}\n{graph.log()}')
    node.destroy_node()

    # each frame's way through the graph in wall time, from the replay publishing it: the
    # undistortion node, the delivery to the evaluator, its queue and its processing add up
    # (the undistortion's report may reach the evaluator only after it published the frame's
    # statistics: that frame's undistort and delivery times are then NaN)
    def parts(s):
        return (s.undistort_ms, s.delivery_ms, s.queue_ms, s.processing_ms)

    timed = [s for s in got['stats'] if np.all(np.isfinite([*parts(s), s.latency_ms]))]
    assert len(timed) >= min(10, len(got['stats'])), len(timed)
    # an untimed frame lacks only what the stages' reports give; its own moments are there
    assert all(np.isfinite([s.queue_ms, s.processing_ms]).all() for s in got['stats'])
    for s in timed:
        assert all(p >= 0 for p in parts(s)) and s.processing_ms >= s.total_ms
        assert abs(sum(parts(s)) - s.latency_ms) < 0.01

    # the algorithm in use before the switch was the parameter file's, and the switch held
    algorithms = [s.algorithm for s in got['stats']]
    assert algorithms[0] == 'ORB' and algorithms[-1] == 'AKAZE'
    assert algorithms.index('AKAZE') == len(algorithms) - algorithms[::-1].index('ORB')

    # metric poses against the ground truth of the bag
    track = load_dataset(hover_dataset).ground_truth().track
    errors = pose_errors(got['pose'], hover_dataset)
    assert len(errors) >= 20
    assert max(e.position_rel_height for e in errors) < 0.01
    assert max(e.rotation_deg for e in errors) < 1.0
    # an error for every pose: ground truth covers the flight
    assert poses_and_errors_agree(got) and len(got['error']) >= 20
    assert max(m.position_rel_height for m in got['error']) < 0.01

    # poses with their covariance: the camera's (the same pose as ~/pose) and the body's, which
    # is the camera's through mocap.yaml's mount, its covariance carried through that lever arm
    from feature_localizer.core.pose_refinement import attached_frame_covariance

    T_cam_body = load_dataset(hover_dataset).mocap.T_body_cam.inverse()
    assert np.linalg.norm(T_cam_body.t) > 0.01  # a real lever arm, or the body test is empty
    poses = {stamp_of(m): m.pose for m in got['pose']}
    bodies = {stamp_of(m): m.pose for m in got['body_cov']}
    assert len(got['camera_cov']) >= 20 and len(bodies) >= 20
    for msg in got['camera_cov']:
        stamp, covariance = stamp_of(msg), np.array(msg.pose.covariance).reshape(6, 6)
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        camera = RigidTransform.from_pose([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
        assert msg.header.frame_id == 'map' and np.all(np.linalg.eigvalsh(covariance) > 0)
        assert np.sqrt(covariance[2, 2]) < 0.01 * camera.t[2]  # σ of height < 1 % of it
        if stamp in poses:
            assert poses[stamp] == msg.pose.pose
        if stamp in bodies:
            expected_pose, expected = attached_frame_covariance(camera, covariance, T_cam_body)
            b = bodies[stamp].pose
            body = RigidTransform.from_pose([b.position.x, b.position.y, b.position.z],
                                            [b.orientation.x, b.orientation.y,
                                             b.orientation.z, b.orientation.w])
            assert np.allclose(body.as_matrix(), expected_pose.as_matrix(), atol=1e-9)
            np.testing.assert_allclose(np.array(bodies[stamp].covariance).reshape(6, 6),
                                       expected, rtol=1e-9, atol=1e-15)

    # odometry of the body (REP 105 names): the body pose, and the velocity since the fix
    # before, in base_link's axes, against the ground truth's motion over the same interval
    assert len(got['body_odometry']) >= 10
    T_body_cam = T_cam_body.inverse()
    speeds = []
    for msg in got['body_odometry']:
        assert msg.header.frame_id == 'map' and msg.child_frame_id == 'base_link'
        stamp = stamp_of(msg)
        if stamp in bodies:
            assert msg.pose.pose == bodies[stamp].pose
        twist = np.array(msg.twist.covariance).reshape(6, 6)
        assert np.all(np.linalg.eigvalsh(twist) > 0)
        v = msg.twist.twist.linear
        p = msg.pose.pose.position
        q = msg.pose.pose.orientation
        body = RigidTransform.from_pose([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
        dt = 0.05  # the truth's body velocity, by central difference
        before, after = track.interpolate(stamp - dt), track.interpolate(stamp + dt)
        if before is None or after is None:  # the flight's first and last instants
            continue
        before, after = before @ T_body_cam, after @ T_body_cam
        true_velocity = body.R.T @ (after.t - before.t) / (2 * dt)
        speeds.append(np.linalg.norm(np.array([v.x, v.y, v.z]) - true_velocity))
    # the hover drifts by centimetres a second; a fix's velocity is good to a few mm/s
    assert len(speeds) >= 10 and np.median(speeds) < 0.02, (len(speeds), np.median(speeds))

    # the decomposition alone (before refinement on the plane) is metric too
    dataset = load_dataset(hover_dataset)
    normal_errors = []
    for msg in got['decomposed']:
        r, t = msg.rotation_cam1_cam2, msg.translation_cam1_cam2
        T_map_cam = RigidTransform.from_pose([t.x, t.y, t.z], [r.x, r.y, r.z, r.w])
        error = pose_error(dataset.map_pose @ T_map_cam, track.interpolate(stamp_of(msg)))
        assert error.position_rel_height < 0.05 and error.rotation_deg < 5.0
        n = np.array([msg.normalvector.x, msg.normalvector.y, msg.normalvector.z])
        normal_errors.append(np.degrees(np.arccos(np.clip(n @ [0, 0, 1], -1, 1))))
    # the map camera looks straight down: the ground normal in cam1 is its optical axis
    assert np.median(normal_errors) < 3.0 and max(normal_errors) < 10.0

    # one row per processed frame in the CSV, and every localized frame has its ground truth:
    # the node's own record, whatever this test's subscriptions saw (before the fix, the first
    # ~2 s of truth were lost when the transform node's subscription matched after replay began)
    assert len(rows) == got['stats'][-1].frames_processed
    localized = [r for r in rows if r['localized'] == '1']
    assert len(localized) >= 20
    without_truth = [r['stamp'] for r in localized if r['position_error_rel_height'] == 'nan']
    assert without_truth == [], (f"{without_truth}, rows {rows[0]['stamp']} to "
                                 f"{rows[-1]['stamp']}\n{graph.log()}")
    assert max(float(r['position_error_rel_height']) for r in localized) < 0.01
    # each localized row carries its pose's σ (x, y, z, yaw), finite and small for this hover
    for row in localized:
        sigmas = [float(row[k]) for k in ('sigma_x_m', 'sigma_y_m', 'sigma_z_m', 'sigma_yaw_deg')]
        assert all(0 < v < 0.05 for v in sigmas[:3]) and 0 < sigmas[3] < 2.0, row

    # the annotated image shows the footprint where the footprint topic puts it
    footprints = {stamp_of(m): m for m in got['footprint']}
    image = annotated_with_footprint(got)
    canvas = image_to_array(image)
    ARTIFACTS.mkdir(exist_ok=True)
    cv2.imwrite(str(ARTIFACTS / 'evaluator_matches.png'), canvas)
    frame_width = dataset.camera.width
    points = [(p.x + frame_width, p.y) for p in footprints[stamp_of(image)].polygon.points]
    assert len(points) == 5
    for x, y in points:
        assert tuple(int(v) for v in canvas[round(y), round(x)]) == FOOTPRINT, (x, y)

    # frustums of the three cameras, and the path
    namespaces = {m.ns for array in got['frustums'] for m in array.markers}
    assert {'map_camera', 'estimated', 'ground_truth', 'path'} <= namespaces
