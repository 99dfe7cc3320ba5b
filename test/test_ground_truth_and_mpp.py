"""Ground-truth interpolation, pose errors, TUM files, and the thesis's meters-per-pixel maths."""

import math

import numpy as np
import pytest

from feature_localizer.core.ground_truth import (
    pose_error,
    PoseBuffer,
    PoseTrack,
    read_tum,
    rmse,
    slerp,
    summarize,
    write_tum,
)
from feature_localizer.core.meters_per_pixel import HIRISE_MPP, NadirCamera
from feature_localizer.core.rigid_transform import quat_xyzw_to_matrix, RigidTransform

NADIR = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])


def yawed(degrees, position):
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return RigidTransform(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ NADIR,
                          np.asarray(position, float))


def test_interpolation_between_mocap_samples_is_linear_and_slerp():
    # 120 Hz mocap of a constant yaw rate (90°/s) and climb (1 m/s)
    stamps = np.arange(0, 1.0, 1 / 120)
    track = PoseTrack.from_transforms(stamps, [yawed(90 * t, [0, 0, 1 + t]) for t in stamps])
    for t in (0.0, 0.0123, 0.5, 0.77777):  # camera frame times
        T = track.interpolate(t)
        expected = yawed(90 * t, [0, 0, 1 + t])
        np.testing.assert_allclose(T.t, expected.t, atol=1e-12)
        np.testing.assert_allclose(T.R, expected.R, atol=1e-9)
    assert track.interpolate(-0.01) is None and track.interpolate(2.0) is None


def test_gap_in_the_mocap_track_gives_no_ground_truth():
    track = PoseTrack.from_transforms([0.0, 0.01, 0.5, 0.51],
                                      [yawed(0, [0, 0, 1])] * 4)
    assert track.interpolate(0.005) is not None
    assert track.interpolate(0.3) is None
    assert track.interpolate(0.3, max_gap_s=1.0) is not None


def test_unsorted_and_duplicate_samples_are_put_in_order():
    track = PoseTrack.from_transforms([0.2, 0.1, 0.1, 0.3],
                                      [yawed(0, [0, 0, z]) for z in (2, 1, 5, 3)])
    np.testing.assert_allclose(track.stamps, [0.1, 0.2, 0.3])
    assert track.interpolate(0.15).t[2] == pytest.approx(1.5)


def stream(buffer, stamps):
    """Feed poses at ``stamps`` (position x = stamp) and return the jumps reported."""
    return [jump for t in stamps if (jump := buffer.append(t, yawed(0, [t, 0, 1])))]


def test_a_single_sample_far_ahead_is_discarded_with_a_report_and_the_buffer_goes_on():
    """Before the fix one pose stamped 10⁶ s ahead made every later sample 'out of order'."""
    buffer = PoseBuffer()
    stamps = [10 + i / 100 for i in range(50)]
    jumps = stream(buffer, stamps[:20] + [1e6 + 10.2] + stamps[20:])
    assert [j.kind for j in jumps] == ['discarded'] and jumps[0].samples == 1
    assert 'discarded 1 ground-truth sample(s) stamped +' in jumps[0].describe()
    assert buffer.latest_stamp == stamps[-1] and len(buffer) == 50
    assert buffer.interpolate(10.405).t[0] == pytest.approx(10.405)


def test_a_jump_back_that_stays_restarts_the_buffer_on_the_new_time_line():
    """A looping replay or a simulated-clock reset: old samples go, the new line is used."""
    buffer = PoseBuffer()
    first = [100 + i / 100 for i in range(100)]
    again = [5 + i / 100 for i in range(30)]
    jumps = stream(buffer, first + again)
    assert [j.kind for j in jumps] == ['restarted']
    assert jumps[0].from_s == pytest.approx(first[-1]) and jumps[0].to_s == pytest.approx(5)
    assert 'jumped back by 95.' in jumps[0].describe()
    assert buffer.interpolate(100.5) is None  # the old time line is gone
    assert buffer.interpolate(5.105).t[0] == pytest.approx(5.105)
    assert len(buffer) == 30


def test_late_samples_are_dropped_and_a_gap_ahead_is_resumed_after():
    buffer = PoseBuffer()
    jumps = stream(buffer, [1.0, 1.01, 1.02, 1.015, 1.02, 5.0, 5.01, 5.02, 5.03, 5.04])
    assert buffer.late == 2
    assert [j.kind for j in jumps] == ['resumed'] and 'gap of 3.98' in jumps[0].describe()
    assert buffer.interpolate(3.0) is None  # no interpolation across the gap
    assert buffer.interpolate(5.025).t[0] == pytest.approx(5.025)


def test_slerp_takes_the_short_way_and_keeps_unit_length():
    q0 = [0, 0, 0, 1.0]
    q1 = [0, 0, -math.sin(math.radians(170) / 2), -math.cos(math.radians(170) / 2)]  # = +170°
    q = slerp(q0, q1, 0.5)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    R = quat_xyzw_to_matrix(q)
    assert math.degrees(math.atan2(R[1, 0], R[0, 0])) == pytest.approx(85.0)


def test_pose_error_separates_position_yaw_and_tilt():
    truth = yawed(10, [1, 2, 50])
    tilt = RigidTransform(np.array([[1, 0, 0], [0, math.cos(0.01), -math.sin(0.01)],
                                    [0, math.sin(0.01), math.cos(0.01)]]), np.zeros(3))
    estimate = RigidTransform(yawed(13, [1.3, 2.4, 50]).R @ tilt.R, np.array([1.3, 2.4, 50]))
    error = pose_error(estimate, truth)
    assert error.position_m == pytest.approx(0.5)
    assert error.position_rel_height == pytest.approx(0.01)
    assert error.tilt_deg == pytest.approx(math.degrees(0.01), abs=1e-9)
    assert error.yaw_deg == pytest.approx(3.0, abs=0.01)
    assert pose_error(yawed(179, [0, 0, 1]), yawed(-179, [0, 0, 1])).yaw_deg == pytest.approx(2)


def test_summary_statistics():
    assert rmse([3.0, 4.0]) == pytest.approx(math.sqrt(12.5))
    errors = [pose_error(yawed(0, [d, 0, 10]), yawed(0, [0, 0, 10])) for d in (0.1, 0.2, 0.6)]
    summary = summarize(errors)
    assert summary['position_m_max'] == pytest.approx(0.6)
    assert summary['position_m_median'] == pytest.approx(0.2)
    assert summary['position_rel_height_rmse'] == pytest.approx(rmse([0.01, 0.02, 0.06]))
    assert math.isnan(summarize([])['yaw_deg_rmse'])


def test_tum_files_round_trip(tmp_path):
    stamps = [1.5, 1.55, 1.6]
    poses = [yawed(a, [a, -a, 2]) for a in (0, 30, 200)]
    path = tmp_path / 'est.txt'
    write_tum(path, stamps, poses)
    first = path.read_text().splitlines()[0].split()
    assert len(first) == 8 and float(first[0]) == 1.5
    read_stamps, read_poses = read_tum(path)
    np.testing.assert_allclose(read_stamps, stamps)
    for a, b in zip(read_poses, poses, strict=True):
        np.testing.assert_allclose(a.as_matrix(), b.as_matrix(), atol=1e-8)


# The thesis's cameras: 752×480 matrix-vision (MT9V034, 6 µm pixels) and 1280×1024 uEye LE
# (5.3 µm). The thesis prints no focal lengths; 373 px and 640 px are the values both of its
# figures imply (MPP ≈ 0.0027·h and 112 m; 0.0016·h and 192 m).
MATRIX_VISION = NadirCamera(focal_px=373.0, resolution_px=752, sensor_size_m=752 * 6e-6)
UEYE_LE = NadirCamera(focal_px=640.0, resolution_px=1280, sensor_size_m=1280 * 5.3e-6)


def test_thesis_meters_per_pixel_and_hirise_heights_are_reproduced():
    assert MATRIX_VISION.meters_per_pixel(1.0) == pytest.approx(0.0027, rel=0.01)
    assert MATRIX_VISION.height_for(HIRISE_MPP) == pytest.approx(112, abs=1)
    assert UEYE_LE.meters_per_pixel(1.0) == pytest.approx(0.0016, rel=0.03)
    assert UEYE_LE.height_for(HIRISE_MPP) == pytest.approx(192, abs=1)


def test_mpp_is_height_over_focal_length_whatever_the_sensor_size():
    for sensor in (1e-3, 4.5e-3, 36e-3):
        camera = NadirCamera(458.654, 752, sensor)
        assert camera.meters_per_pixel(60.0) == pytest.approx(60.0 / 458.654)
        assert camera.height_for(camera.meters_per_pixel(60.0)) == pytest.approx(60.0)
