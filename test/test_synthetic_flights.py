"""Synthetic flights: scenario manifests, trajectories, dataset folders, `synth` and `extract`."""

from __future__ import annotations

import math
from pathlib import Path
import shutil
import subprocess

import cv2
import numpy as np
import pytest
import yaml

from feature_localizer.core.ground_truth import heading_deg, pose_error
from feature_localizer.errors import ConfigError
from feature_localizer.io.bag_reader import BagReader
from feature_localizer.io.dataset import load_dataset
from feature_localizer.io.image_messages import image_to_array
from feature_localizer.sim.camera_renderer import CameraRenderer
from feature_localizer.sim.flight_writer import (
    frame_times,
    FrameRenderer,
    load_texture,
    write_flight,
)
from feature_localizer.sim.scenario import load_scenario, scenario_names


def feature_localizer(*args):
    command = shutil.which('feature-localizer')
    assert command is not None, 'feature-localizer is not on PATH'
    return subprocess.run([command, *map(str, args)], capture_output=True, text=True,
                          timeout=300)


def tilt_deg(T_world_body) -> float:
    """Angle between the body's z axis and world up."""
    return math.degrees(math.acos(np.clip(T_world_body.R[2, 2], -1.0, 1.0)))


def test_the_package_ships_the_three_thesis_scenarios():
    assert {'hover_rotate', 'z_sweep', 'survey'} <= set(scenario_names())


def test_z_sweep_runs_the_frame_to_map_scale_from_half_to_four_without_other_motion():
    scenario = load_scenario('z_sweep')
    renderer = FrameRenderer(scenario, load_texture(scenario))
    poses = [renderer.camera_pose(t) for t in np.linspace(0, scenario.duration_s, 301)]
    scales = np.array([T.t[2] for T in poses]) / scenario.map.height_m
    assert scales.min() == pytest.approx(0.5, abs=0.02)
    assert scales.max() == pytest.approx(4.0, abs=0.05)
    assert np.ptp([T.t[:2] for T in poses], axis=0).max() < 1e-9
    assert max(pose_error(T, poses[0]).rotation_deg for T in poses) < 1e-6


def test_hover_rotate_turns_three_times_near_the_map_height():
    scenario = load_scenario('hover_rotate')
    times = np.linspace(0, scenario.duration_s, 721)
    bodies = [scenario.trajectory.pose(t) for t in times]
    headings = np.unwrap(np.radians([heading_deg(T) for T in bodies]))
    assert math.degrees(headings[-1] - headings[0]) == pytest.approx(1080, abs=1)
    heights = np.array([T.t[2] for T in bodies])
    assert np.all(np.abs(heights - scenario.map.height_m) < 0.05)


def test_survey_tilts_up_to_ten_degrees_and_changes_heading():
    scenario = load_scenario('survey')
    bodies = [scenario.trajectory.pose(t) for t in np.linspace(0, scenario.duration_s, 2401)]
    tilts = [tilt_deg(T) for T in bodies]
    assert 7.0 < max(tilts) <= 10.0 + 1e-9
    headings = np.unwrap(np.radians([heading_deg(T) for T in bodies]))
    assert math.degrees(np.ptp(headings)) >= 3 * 180 - 1
    xy = np.array([T.t[:2] for T in bodies])
    assert np.ptp(xy[:, 0]) == pytest.approx(1.2, abs=0.01)
    assert np.ptp(xy[:, 1]) == pytest.approx(0.9, abs=0.01)


@pytest.fixture(scope='module')
def survey_dataset(tmp_path_factory) -> tuple[Path, object]:
    """Two seconds of the survey (15 ms mocap clock offset, motion blur) as a dataset."""
    scenario = load_scenario('survey', duration_s=2.0)
    out = tmp_path_factory.mktemp('survey') / 'dataset'
    report = write_flight(scenario, out)
    assert (report.frames, report.mocap_poses) == (41, 241)
    return out, scenario


@pytest.mark.slow
def test_a_vibrating_flight_jitters_about_its_path_by_the_rms_and_band_it_was_given():
    """survey_30hz_shaky against survey_30hz: the same path, 1° / 0.5° / 4 mm RMS, 0.3–12 Hz."""
    smooth = load_scenario('survey_30hz').trajectory
    shaky = load_scenario('survey_30hz_shaky')
    rate = 200.0
    times = np.arange(0.0, shaky.duration_s, 1 / rate)
    jitter = []
    for t in times:
        base, moved = smooth.pose(t), shaky.trajectory.pose(t)
        R = base.R.T @ moved.R  # body-frame jitter: R = attitude(roll, pitch, yaw)
        jitter.append([math.atan2(R[2, 1], R[2, 2]), -math.asin(R[2, 0]),
                       math.atan2(R[1, 0], R[0, 0]), *(moved.t - base.t)])
    jitter = np.array(jitter)
    rms = np.sqrt(np.mean(jitter ** 2, axis=0))
    assert np.degrees(rms[:2]) == pytest.approx([1.0, 1.0], rel=0.15)
    assert np.degrees(rms[2]) == pytest.approx(0.5, rel=0.15)
    assert rms[3:] == pytest.approx([0.004] * 3, rel=0.15)
    spectrum = np.abs(np.fft.rfft(jitter[:, 0])) ** 2
    frequencies = np.fft.rfftfreq(len(times), 1 / rate)
    assert spectrum[frequencies > 12.5].sum() < 1e-3 * spectrum.sum()  # nothing above the band
    again = load_scenario('survey_30hz_shaky').trajectory.pose(7.3)
    assert np.array_equal(again.R, shaky.trajectory.pose(7.3).R)  # a function of time, seeded


def test_dataset_folder_holds_what_the_architecture_names(survey_dataset):
    out, scenario = survey_dataset
    dataset = load_dataset(out)
    assert dataset.image_topic == '/cam0/image_raw' and dataset.mocap_topic == '/vicon/mav/pose'
    assert dataset.camera.distortion_model == 'radtan'
    map_view = dataset.map_view()
    assert map_view.image.shape == (960, 1504)
    assert map_view.plane_distance == pytest.approx(2.0)
    with BagReader(dataset.bag) as bag:
        assert {name: (info.msgtype, info.count) for name, info in bag.topics.items()} == {
            '/cam0/image_raw': ('sensor_msgs/msg/Image', 41),
            '/cam0/camera_info': ('sensor_msgs/msg/CameraInfo', 41),
            '/vicon/mav/pose': ('geometry_msgs/msg/PoseStamped', 241)}
        stamps = [item.timestamp_ns for item in bag.messages()]
    assert stamps == sorted(stamps)


@pytest.mark.slow
def test_ground_truth_from_the_bag_is_the_flown_camera_pose_despite_the_clock_offset(
        survey_dataset):
    """Mocap poses, brought into the world and back onto the camera clock, give T_world_cam."""
    out, scenario = survey_dataset
    dataset = load_dataset(out)
    assert dataset.mocap.time_offset_s == pytest.approx(0.015)
    track = dataset.ground_truth().track
    renderer = FrameRenderer(scenario, load_texture(scenario))
    for t in frame_times(scenario)[1:-1]:
        truth = track.interpolate(scenario.start_time_s + t)
        error = pose_error(truth, renderer.camera_pose(t))
        # 120 Hz samples interpolated linearly: sub-millimetre, hundredths of a degree
        assert error.position_m < 5e-4 and error.rotation_deg < 0.05


@pytest.mark.slow
def test_same_seed_renders_the_same_bag_and_another_seed_other_noise(tmp_path):
    def first_frame(seed: int, name: str) -> np.ndarray:
        scenario = load_scenario('hover_rotate', duration_s=0.1)
        scenario = type(scenario)(**{**scenario.__dict__, 'seed': seed})
        write_flight(scenario, tmp_path / name)
        with BagReader(tmp_path / name / 'bag') as bag:
            return image_to_array(next(bag.messages(['/cam0/image_raw'])).message)

    a, b, c = first_frame(5, 'a'), first_frame(5, 'b'), first_frame(6, 'c')
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c) and np.abs(a.astype(int) - c).mean() < 5


@pytest.mark.slow
@pytest.mark.parametrize('bag_format', ['mcap', 'ros1'])
def test_extract_returns_the_exact_rendered_frame_and_its_pose(tmp_path, bag_format):
    manifest = tmp_path / 'clean.yaml'
    manifest.write_text(yaml.safe_dump({
        'name': 'clean', 'duration_s': 1.0, 'seed': 0,
        'sensor': {'noise_sigma': 0.0, 'gain_amplitude': 0.0},
        'trajectory': {'type': 'hover_rotate', 'height': 1.0, 'turns': 1}}))
    out = tmp_path / 'clean'
    synth = feature_localizer('synth', manifest, '--out', out, '--format', bag_format)
    assert synth.returncode == 0, synth.stderr
    assert '21 frames' in synth.stdout and 'frames/s' in synth.stdout

    frame_png = tmp_path / 'frame.png'
    run = feature_localizer('extract', out, '--index', 12, '--out', frame_png)
    assert run.returncode == 0, run.stderr
    report = yaml.safe_load(run.stdout)
    scenario = load_scenario(manifest)
    t = 12 / scenario.camera_rate_hz
    assert report['index'] == 12
    assert report['stamp'] == pytest.approx(scenario.start_time_s + t, abs=1e-6)
    renderer = FrameRenderer(scenario, load_texture(scenario))
    expected = CameraRenderer(load_texture(scenario), scenario.camera).render(
        renderer.camera_pose(t))
    assert np.array_equal(cv2.imread(str(frame_png), cv2.IMREAD_UNCHANGED), expected)
    truth = renderer.camera_pose(t)
    assert np.allclose(report['ground_truth']['position'], truth.t, atol=1e-9)
    assert np.allclose(np.abs(np.dot(report['ground_truth']['orientation'], truth.quat_xyzw)),
                       1.0, atol=1e-12)

    by_time = feature_localizer('extract', out / ('bag.bag' if bag_format == 'ros1' else 'bag'),
                                '--time', 0.61, '--out', tmp_path / 'by_time.png')
    assert by_time.returncode == 0, by_time.stderr
    assert yaml.safe_load(by_time.stdout)['index'] == 12  # 0.60 s is the nearest frame
    assert 'ground_truth' not in yaml.safe_load(by_time.stdout)


@pytest.mark.slow
def test_extract_keeps_colour_frames_in_their_colours(tmp_path):
    manifest = tmp_path / 'colour.yaml'
    manifest.write_text(yaml.safe_dump({
        'name': 'colour', 'duration_s': 0.1, 'texture': {'color': True},
        'sensor': {'noise_sigma': 0.0, 'gain_amplitude': 0.0},
        'trajectory': {'type': 'z_sweep'}}))
    out = tmp_path / 'colour'
    assert feature_localizer('synth', manifest, '--out', out).returncode == 0
    with BagReader(out / 'bag') as bag:
        msg = next(bag.messages(['/cam0/image_raw'])).message
    assert msg.encoding == 'rgb8'
    run = feature_localizer('extract', out, '--index', 0, '--out', tmp_path / 'c.png')
    assert run.returncode == 0, run.stderr
    png = cv2.imread(str(tmp_path / 'c.png'), cv2.IMREAD_UNCHANGED)
    assert png.shape == (480, 752, 3)
    assert np.array_equal(png, image_to_array(msg)[:, :, ::-1])  # BGR on disk
    assert np.abs(png[:, :, 0].astype(int) - png[:, :, 2]).mean() > 1  # really colour


@pytest.mark.parametrize(('document', 'complaint'), [
    ({'name': 'x', 'trajectory': {'type': 'loop'}}, "key 'trajectory': unknown trajectory"),
    ({'name': 'x', 'trajectory': {'type': 'survey', 'lanez': 3}},
     "key 'trajectory': trajectory 'survey'"),
    ({'name': 'x', 'trajectory': {'type': 'survey'}, 'sensr': {}}, "key 'sensr': unknown key"),
    ({'name': 'x', 'trajectory': {'type': 'survey'}, 'sensor': {'noise_sigma': 'a'}},
     "key 'sensor.noise_sigma': expected a number"),
    ({'trajectory': {'type': 'survey'}}, "key 'name': missing"),
    ({'name': 'x', 'trajectory': {'type': 'survey'}, 'map': {'intrinsics': [1, 2]}},
     "key 'map.intrinsics': expected 4 numbers"),
    ({'name': 'x', 'trajectory': {'type': 'survey'}, 'vibration': {'tilt_rms': 1.0}},
     "key 'vibration.tilt_rms': unknown key"),
    ({'name': 'x', 'trajectory': {'type': 'survey'}, 'vibration': {'max_hz': 0.2}},
     "key 'vibration': vibration: need 0 < min_hz < max_hz"),
    ({'name': 'x', 'trajectory': {'type': 'survey'}, 'vibration': {'yaw_rms_deg': -1}},
     "key 'vibration': vibration: RMS values must be ≥ 0"),
])
def test_a_malformed_manifest_names_the_file_and_the_key(tmp_path, document, complaint):
    manifest = tmp_path / 'bad.yaml'
    manifest.write_text(yaml.safe_dump(document))
    with pytest.raises(ConfigError) as raised:
        load_scenario(manifest)
    assert str(raised.value).startswith(str(manifest)) and complaint in str(raised.value)


def test_synth_and_extract_refuse_bad_input_with_one_line_and_status_2(tmp_path):
    unknown = feature_localizer('synth', 'no_such_scenario', '--out', tmp_path / 'x')
    assert unknown.returncode == 2 and 'hover_rotate' in unknown.stderr
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'keep.txt').write_text('mine')
    occupied = feature_localizer('synth', 'z_sweep', '--duration', 0.1, '--out',
                                 tmp_path / 'full')
    assert occupied.returncode == 2 and 'not empty' in occupied.stderr
    assert (tmp_path / 'full' / 'keep.txt').read_text() == 'mine'
    missing = feature_localizer('extract', tmp_path / 'nothing', '--index', 0, '--out',
                                tmp_path / 'f.png')
    assert missing.returncode == 2 and 'no such bag' in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1
