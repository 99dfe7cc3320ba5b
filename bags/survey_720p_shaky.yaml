# A third camera, a map coarser than its frames, and jitter: rendered to check flight mode on a
# set-up nothing was tuned on (it found the blur check refusing correct frames).
name: survey_720p_shaky
description: >-
  A 1280x720 camera behind a wide lens (config/camchain_1280x720.yaml: radtan, 85 deg across,
  on /cam/image_raw) flying a lawn-mower at 1.4 m (20 s, 30 Hz camera, 600 frames) over the
  forest orthophoto, mirrored beyond the poster's edges; the map is a view from 3.0 m, turned
  by 20 deg and off-centre, so its pixels (3.3 mm) are coarser than the frames' (2.0 mm).
  The jitter of a small multirotor: 1.2 deg RMS of roll and of pitch, 0.6 deg of yaw, 5 mm,
  0.5-14 Hz; 6 ms exposure with motion blur, noisier frames (2 grey levels), a 12 ms mocap
  clock offset.
duration_s: 20.0
camera_rate_hz: 30
mocap_rate_hz: 120
seed: 93
time_offset_s: 0.012
camchain: config/camchain_1280x720.yaml
texture: {image: yellowstone_forest.png, gsd_m: 0.00175, border: mirror}
map:
  height_m: 3.0
  centre_xy: [0.1, -0.05]
  yaw_deg: 20.0
sensor: {noise_sigma: 2.0, gain_amplitude: 0.12, gain_period_s: 7.0, exposure_s: 0.006,
  blur_samples: 3}
trajectory: {type: survey, height: 1.4, width: 1.2, length: 0.8, lanes: 3, max_tilt_deg: 10.0}
vibration: {tilt_rms_deg: 1.2, yaw_rms_deg: 0.6, position_rms_m: 0.005, min_hz: 0.5,
  max_hz: 14.0}
