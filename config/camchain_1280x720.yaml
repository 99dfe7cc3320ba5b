# Kalibr camchain of a third set-up: cam0 is a 1280x720 global-shutter camera behind a wide lens
# (radtan distortion, 85 deg across), cam1 the map camera (no distortion; a manifest's map:
# section sets its intrinsics and resolution).
cam0:
  camera_model: pinhole
  intrinsics: [702.4, 701.1, 641.7, 357.2]
  distortion_model: radtan
  distortion_coeffs: [-0.2984, 0.0893, 0.00047, -0.00031]
  resolution: [1280, 720]
  rostopic: /cam/image_raw
  timeshift_cam_imu: 0.0
  cam_overlaps: []
cam1:
  camera_model: pinhole
  intrinsics: [917.308, 914.592, 751.5, 479.5]
  distortion_model: none
  distortion_coeffs: [0.0, 0.0, 0.0, 0.0]
  resolution: [1504, 960]
  rostopic: /cam1/image_raw
