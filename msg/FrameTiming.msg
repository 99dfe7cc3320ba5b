# When a stage of the graph passed a camera frame on, as wall time on this machine (a frame's
# stamp is bag time, not wall time): bag_replay_node when it published the frame, and
# image_undistort_node when it published it undistorted. The localizing nodes put these
# together into FrameStatistics' latency fields.

# The frame's stamp (header.stamp of the Image); frame_id is the frame's, where known.
std_msgs/Header header
# replay or undistort
string stage
# The system clock when the stage published the frame.
builtin_interfaces/Time wall
