# Parameters of position_rotation_transform_node, in the form `ros2 param dump` writes.
# A relative transform_file is resolved against the working directory; the launch files pass
# the installed share/feature_localizer/config/mocap.yaml instead.
position_rotation_transform_node:
  ros__parameters:
    transform_file: config/mocap.yaml
    input_type: PoseStamped
    input_reliability: best_effort   # or reliable: loses no sample (needs a reliable publisher)
    frame_id: map                # REP 105: the world frame is map
