# Parameters of the picture_align graph (feature-localizer launch picture_align, or
# ros2 launch feature_localizer picture_align.launch.py). The dataset folder sets bag,
# camchain_file and dataset; everything else is here.
bag_replay_node:
  ros__parameters:
    rate: 1.0
    start_offset: 0.0
    loop: false
    publish_clock: true
    wait_timeout: 30.0
    exit_when_done: true
image_undistort_node:
  ros__parameters:
    policy: keep
    alpha: 0.0
picture_align_node:
  ros__parameters:
    algorithm: ORB             # SIFT | SURF | USURF | ORB | AKAZE | BRISK | KAZE | DET+DESC
    max_features: 2000
    ratio: 0.75
