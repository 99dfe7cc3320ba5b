# The survey flight at a 30 Hz camera, in half the time: camera rate, measured rather than extrapolated.
name: survey_30hz
description: >-
  The survey's lawn-mower (four 1.2 m passes over a 0.9 m strip at 1.0 m, 180 deg yaw turns
  between passes, roll and pitch within 10 deg) flown in 30 s instead of 60, twice as fast, with a
  30 Hz camera: 900 frames. Same wide map (1504x960 from 2.0 m), clock offset, 8 ms exposure with
  motion blur and exposure change as survey. For the camera-rate measurements (every frame of a
  30 Hz camera); long runs loop it.
duration_s: 30
camera_rate_hz: 30
mocap_rate_hz: 120
seed: 4
time_offset_s: 0.015
texture: {image: yellowstone_forest.png, gsd_m: 0.00175}
map:
  height_m: 2.0
  centre_xy: [0.0, 0.0]
  yaw_deg: 0.0
  intrinsics: [917.308, 914.592, 751.5, 479.5]
  resolution: [1504, 960]
sensor: {noise_sigma: 1.5, gain_amplitude: 0.15, gain_period_s: 10.0, exposure_s: 0.008,
         blur_samples: 3}
trajectory: {type: survey, height: 1.0, width: 1.2, length: 0.9, lanes: 4, max_tilt_deg: 10.0}
