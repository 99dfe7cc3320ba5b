# Hover near the map's height and yaw three full turns: matches against rotation (thesis 5.2).
name: hover_rotate
description: >-
  The MAV hovers at 1.0 m over the centre of the map, which cam1 took from the same height,
  and yaws three full turns at 30 deg/s; position drifts by up to 3 cm and roll/pitch wobble
  by up to 2 deg. Scale between frame and map stays near 1, rotation sweeps 0-360 deg.
duration_s: 36
camera_rate_hz: 20
mocap_rate_hz: 120
seed: 1
texture: {image: yellowstone_forest.png, gsd_m: 0.00175}
map: {height_m: 1.0, centre_xy: [0.0, 0.0], yaw_deg: 0.0}
sensor: {noise_sigma: 1.5, gain_amplitude: 0.1, gain_period_s: 12.0}
trajectory: {type: hover_rotate, height: 1.0, turns: 3, drift: 0.03, tilt_deg: 2.0}
