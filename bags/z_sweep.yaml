# Pure vertical motion: matches against scale (thesis 5.1), frame/map scale about 0.5x to 4x.
name: z_sweep
description: >-
  The map is taken at 0.6 m, as in the thesis. The camera (5 cm below the body) rises from
  0.3 m to 2.4 m and descends again over 30 s with no horizontal motion or rotation, so one
  frame pixel covers from 0.5 to 4 map pixels. At 0.3 m the poster's print resolution (1.75 mm per texel) is coarser than
  the camera's sampling, as it would be in a real flight room.
duration_s: 30
camera_rate_hz: 20
mocap_rate_hz: 120
seed: 2
texture: {image: yellowstone_forest.png, gsd_m: 0.00175}
map: {height_m: 0.6, centre_xy: [0.0, 0.0], yaw_deg: 0.0}
sensor: {noise_sigma: 1.5, gain_amplitude: 0.0}
# yaw 90°: the body faces world +y, so the image top points north like the map's
trajectory: {type: z_sweep, z_min: 0.35, z_max: 2.45, yaw_deg: 90.0}
