# The chosen solution of the decomposition of the homography between the map camera (cam1) and
# the MAV camera (cam2). Frames are camera optical frames (x right, y down, z forward).
# Convention (as the package's T_a_b names): a point X given in cam2 is X_cam1 = R * X_cam2 + t,
# i.e. rotation and translation are the pose of cam2 expressed in cam1.

# Time of the MAV camera image the homography was estimated from; frame_id is the cam1 frame.
std_msgs/Header header

# R_cam1_cam2: orientation of the MAV camera in the map camera frame.
geometry_msgs/Quaternion rotation_cam1_cam2

# t_cam1_cam2: position of the MAV camera in the map camera frame. In metres when the map
# camera's distance to the ground plane is known (the normal case: it comes from map_pose.yaml);
# otherwise divided by that distance (the t/d of the decomposition) and so without unit.
geometry_msgs/Vector3 translation_cam1_cam2

# Unit normal of the ground plane in the cam1 frame, pointing from the camera towards the plane
# (n . X = d > 0 for points X of the plane).
geometry_msgs/Vector3 normalvector
