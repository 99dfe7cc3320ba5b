# survey_30hz with a multirotor's jitter on top: motion no constant-velocity model predicts.
name: survey_30hz_shaky
description: >-
  survey_30hz's lawn-mower (30 s, 30 Hz camera, 900 frames, the same map, clock offset, 8 ms
  exposure with motion blur and exposure change) with the attitude and position jitter of a
  small multirotor on top: 1 deg RMS of roll and of pitch, 0.5 deg of yaw, 4 mm of position,
  between 0.3 and 12 Hz. Predicted at constant velocity from the two frames before (their
  true poses), a frame is off by 18 px in median and 28 px at the 90th percentile, against
  0.1 and 2.3 px on survey_30hz: tracking and prior-aided detection under real motion.
duration_s: 30
camera_rate_hz: 30
mocap_rate_hz: 120
seed: 21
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
vibration: {tilt_rms_deg: 1.0, yaw_rms_deg: 0.5, position_rms_m: 0.004, min_hz: 0.3, max_hz: 12.0}
