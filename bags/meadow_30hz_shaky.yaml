# Another camera over another orthophoto, shaking harder than survey_30hz_shaky.
name: meadow_30hz_shaky
description: >-
  A lawn-mower flight (30 s, 30 Hz camera, 900 frames) over the NEON meadow orthophoto printed
  at 2.5 mm per texel, with a second set-up (config/camchain_640x512.yaml: a 640x512 camera
  with a wider lens and radtan distortion, on /camera/image_raw) and the jitter of a small
  multirotor in gusts: 1.5 deg RMS of roll and of pitch, 0.8 deg of yaw, 6 mm of position,
  between 0.5 and 15 Hz; 8 ms exposure with motion blur, noisier frames (2 grey levels), a
  10 ms mocap clock offset. The orthophoto (deepforest's second NEON crop, named meadow here as
  in the sample data) is another forest with a road through it, whose edges give lines, not
  corners. Flight mode's prior, tracking and re-anchoring on a flight they were not tuned on.
duration_s: 30
camera_rate_hz: 30
mocap_rate_hz: 120
seed: 37
time_offset_s: 0.010
camchain: config/camchain_640x512.yaml
texture: {image: yellowstone_meadow.png, gsd_m: 0.0025}
map:
  height_m: 2.0
  centre_xy: [0.0, 0.0]
  yaw_deg: 0.0
sensor: {noise_sigma: 2.0, gain_amplitude: 0.15, gain_period_s: 8.0, exposure_s: 0.008,
         blur_samples: 3}
trajectory: {type: survey, height: 1.0, width: 1.2, length: 0.9, lanes: 4, max_tilt_deg: 12.0}
vibration: {tilt_rms_deg: 1.5, yaw_rms_deg: 0.8, position_rms_m: 0.006, min_hz: 0.5, max_hz: 15.0}
