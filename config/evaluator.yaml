# Parameters of the evaluator graph (feature-localizer launch evaluator, or
# ros2 launch feature_localizer extractor_descriptor_evaluator.launch.py). The dataset folder
# sets bag, camchain_file, transform_file and dataset; everything else is here.
bag_replay_node:
  ros__parameters:
    rate: 1.0                  # playback speed factor
    start_offset: 0.0          # seconds of the bag to skip
    loop: false
    publish_clock: true
    wait_timeout: 30.0
    exit_when_done: true
image_undistort_node:
  ros__parameters:
    policy: keep               # keep the calibration's K (or: optimal)
    alpha: 0.0
extractor_descriptor_evaluator_node:
  ros__parameters:
    algorithm: ORB             # SIFT | SURF | USURF | ORB | AKAZE | BRISK | KAZE | DET+DESC
    max_features: 2000
    ratio: 0.75
    world_frame: map           # REP 105 names: map (world), base_link (body)
    camera_frame: cam0_optical_frame
    body_frame: base_link
    map_frame: cam1
    integrity_checks: true     # report only poses that pass the integrity checks
    results_csv: ''            # a path to write one row per frame
position_rotation_transform_node:
  ros__parameters:
    input_type: PoseStamped
    input_reliability: reliable     # the replay publishes reliably: lose no mocap sample
    frame_id: map
camera_visualisation_node:
  ros__parameters:
    world_frame: map
    rate_hz: 10.0
    path_length: 2000
