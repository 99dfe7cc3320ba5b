# Error of the estimated MAV camera pose against the ground-truth one at the frame's stamp.

# Stamp of the frame; frame_id is the world frame.
std_msgs/Header header

float64 position_m            # distance of the camera centres, metres
float64 position_rel_height   # position_m over the true camera's height above the ground
float64 yaw_deg               # difference of the headings (image x axis on the ground), [0, 180]
float64 tilt_deg              # angle between the optical axes
float64 rotation_deg          # angle of the rotation between the two orientations
