# A lawn-mower flight with roll/pitch up to 10 deg and yaw changes: the general case.
name: survey
description: >-
  Four 1.2 m passes over a 0.9 m wide strip at 1.0 m height, side-stepping and yawing 180 deg
  between passes; pitch follows each pass's acceleration and braking, roll the side-step, with
  gusts, all within 10 deg. The map is a wide view (1504x960, f = 917 px) from 2.0 m, so frame
  and map have about the same metres per pixel; parts of some frames leave the map.
  Mocap runs 15 ms ahead of the camera clock, and frames are exposed for 8 ms (motion blur).
duration_s: 60
camera_rate_hz: 20
mocap_rate_hz: 120
seed: 3
time_offset_s: 0.015
texture: {image: yellowstone_forest.png, gsd_m: 0.00175}
map:
  height_m: 2.0
  centre_xy: [0.0, 0.0]
  yaw_deg: 0.0
  intrinsics: [917.308, 914.592, 751.5, 479.5]
  resolution: [1504, 960]
sensor: {noise_sigma: 1.5, gain_amplitude: 0.15, gain_period_s: 20.0, exposure_s: 0.008,
         blur_samples: 3}
trajectory: {type: survey, height: 1.0, width: 1.2, length: 0.9, lanes: 4, max_tilt_deg: 10.0}
