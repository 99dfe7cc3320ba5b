# What one MAV camera frame gave the localizer (picture_align, extractor_descriptor_evaluator),
# one message per processed frame, for plotting features, matches and inliers against time.

# Stamp of the frame; frame_id is the frame's.
std_msgs/Header header

# Feature algorithm in use (SIFT, SURF, USURF, ORB, AKAZE, BRISK, DETECTOR+DESCRIPTOR, ...).
string algorithm

uint32 features_map        # keypoints of the map image for this algorithm
uint32 features_frame      # keypoints of the frame
uint32 matches             # matches that passed the ratio test
uint32 inliers             # matches supporting the homography (RANSAC/MAGSAC inliers)
float32 inlier_ratio       # inliers / matches (0 without matches)
bool localized             # a metric pose was found
string failure             # why not, if not localized; empty otherwise
# The check that failed the frame, empty when localized: features, homography, decomposition
# (the pipeline's stages, feature_localizer.core.localizer.STAGE_CHECKS); an integrity check
# that a pose failed: covariance, support, spread, blur, uniqueness, uncertainty
# (feature_localizer.core.integrity.CHECKS); or, in flight mode, prior, window, gate, stamp,
# repeat, track (feature_localizer.core.flight.FLIGHT_CHECKS).
string check

# How the frame was localized: frame (against the whole map), or flight mode's prior (windowed
# by a prior), global (no prior yet: the whole map pyramid), lost (searching again after
# failures) or track (the last detection's points followed into the frame); and where the
# prior came from (track, initial_pose, initialpose, with +imu or +range when a sensor
# sharpened it; empty without a prior).
string mode
string prior_source
# How many times the prior's standard deviations were widened by what the last fixes showed
# of the track model's error (feature_localizer.core.prior.Inflation): horizontal position,
# height, yaw, tilt; 1 where not widened or a sensor's replaced them, 0 without a prior.
float32[4] prior_widening

# Milliseconds per pipeline stage (0 for a stage that did not run).
float32 detect_ms
float32 match_ms
float32 homography_ms
float32 decompose_ms
float32 refine_ms
float32 total_ms

# Camera frames received and not processed so far because processing was busy (newest wins).
uint64 frames_dropped
# Frames processed so far.
uint64 frames_processed

# The frame's way through the graph, as wall time on this machine (ms), from the moment
# bag_replay_node published it (its FrameTiming on /frame_timing); NaN where a stage's timing
# did not come (no replay or undistortion node timing frames, or not in time).
# replay published → image_undistort_node published it undistorted (with in-process
# undistortion: the decoding and undistortion in this node, a part of processing_ms)
float32 undistort_ms
# the last stage before this node published the frame → this node received it
float32 delivery_ms
# received → this node's worker took it (while it finished the frame before)
float32 queue_ms
# the worker took it → this message and the pose published (decoding, localizing: total_ms)
float32 processing_ms
# replay published → this message and the pose published: the latency the graph adds
# beyond the camera (undistort_ms + delivery_ms + queue_ms + processing_ms, or without
# undistort_ms when it is this node's)
float32 latency_ms
