# Flight mode's envelope: a descent over 8× of scale change, two yaw turns, tilt up to 20°.
name: envelope
description: >-
  The NEON forest orthophoto at its true 0.1 m per texel is the world (mirrored beyond its
  edges, so the ground goes on past the map). The map is another day's view of its central
  200 m × 200 m: 0.2 m per pixel (1000 × 1000 px, coarser than the ground), brighter, with a
  gamma of 0.8 and a ±25 % shading ramp across it. The MAV descends from 416 m to 52 m in 40 s
  at a constant rate of log-height (frame GSD / map GSD from 4.5 down to 0.57; at 52 m a nadir
  frame pixel is one texel, never finer), yaws 2.25 turns, circles 30 m around the centre, and
  tilts up to 8° at the top and 20° from half-way down. 20 Hz camera, 100 Hz IMU (1° tilt
  bias, 0.3° noise), 20 Hz rangefinder (2 cm + 1 % noise).
duration_s: 40
camera_rate_hz: 20
mocap_rate_hz: 100
seed: 5
texture: {image: yellowstone_forest.png, gsd_m: 0.1, border: mirror}
map:
  height_m: 300.0
  centre_xy: [0.0, 0.0]
  yaw_deg: 0.0
  intrinsics: [1500.0, 1500.0, 499.5, 499.5]
  resolution: [1000, 1000]
  gain: 0.95
  gamma: 0.8
  shading: 0.2
sensor: {noise_sigma: 1.5, gain_amplitude: 0.1, gain_period_s: 15.0, imu_rate_hz: 100,
         imu_noise_deg: 0.3, imu_bias_deg: 1.0, range_rate_hz: 20, range_noise_m: 0.02,
         range_noise_rel: 0.01, range_max_m: 1000.0}
trajectory: {type: envelope, z_start: 416.0, z_end: 52.0, turns: 2.25, radius: 30.0,
             max_tilt_deg: 20.0, high_tilt_deg: 8.0}
