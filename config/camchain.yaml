# Kalibr camchain of the default set-up: cam0 is the MAV's downward 752×480 global-shutter camera
# (radtan distortion), cam1 the map camera that took map.png (no distortion).
cam0:
  camera_model: pinhole
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  distortion_model: radtan
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
  timeshift_cam_imu: 0.0
  cam_overlaps: []
cam1:
  camera_model: pinhole
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  distortion_model: none
  distortion_coeffs: [0.0, 0.0, 0.0, 0.0]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
