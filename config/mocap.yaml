# Mocap frame -> world frame, and the camera's mount on the MAV body (row-major 4×4 matrices).
# T_world_cam = T_world_mocap · T_mocap_body · T_body_cam. Quaternions elsewhere are [x, y, z, w].
topic: /vicon/mav/pose
# The mocap frame's origin sits 1.5 m east and 0.2 m north of the world origin, its x axis
# points north (a 90° yaw between the two frames).
T_world_mocap:
  - [0.0, -1.0, 0.0, 1.5]
  - [1.0,  0.0, 0.0, 0.2]
  - [0.0,  0.0, 1.0, 0.0]
  - [0.0,  0.0, 0.0, 1.0]
# Downward camera, image top towards the nose: optical x = body -y, optical y = body -x,
# optical z = body -z (looking down), 5 cm below the body origin.
T_body_cam:
  - [0.0, -1.0,  0.0,  0.0]
  - [-1.0, 0.0,  0.0,  0.0]
  - [0.0,  0.0, -1.0, -0.05]
  - [0.0,  0.0,  0.0,  1.0]
