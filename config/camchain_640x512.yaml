# Kalibr camchain of a second set-up: cam0 is a 640x512 global-shutter camera behind a wider
# lens than the thesis's (radtan distortion, 75 deg across), cam1 the map camera (no distortion;
# a manifest's map: section sets its intrinsics and resolution).
cam0:
  camera_model: pinhole
  intrinsics: [417.9, 418.6, 318.4, 259.1]
  distortion_model: radtan
  distortion_coeffs: [-0.2512, 0.0617, -0.00031, 0.00024]
  resolution: [640, 512]
  rostopic: /camera/image_raw
  timeshift_cam_imu: 0.0
  cam_overlaps: []
cam1:
  camera_model: pinhole
  intrinsics: [917.308, 914.592, 639.5, 399.5]
  distortion_model: none
  distortion_coeffs: [0.0, 0.0, 0.0, 0.0]
  resolution: [1280, 800]
  rostopic: /cam1/image_raw
