# Calibration of the pose covariance (feature_localizer.core.covariance_calibration),
# frame mode (algorithms) fitted by: feature-localizer calibrate hover_rotate z_sweep --algorithm SIFT SURF USURF ORB AKAZE BRISK --every 2
# flight mode (flight_algorithms) fitted by: feature-localizer calibrate hover_rotate z_sweep envelope --algorithm SIFT SURF USURF ORB AKAZE BRISK --every 2 --mode flight
tuned_on:
- hover_rotate
- z_sweep
algorithms:
  SIFT:
    variance_factor: 2.051
    scale_exponent: 0.0
    frames: 451
    far_frames: 209
  SURF:
    variance_factor: 0.986
    scale_exponent: 0.294
    frames: 451
    far_frames: 205
  USURF:
    variance_factor: 0.741
    scale_exponent: 0.79
    frames: 130
    far_frames: 207
  ORB:
    variance_factor: 1.026
    scale_exponent: 1.252
    frames: 451
    far_frames: 148
  AKAZE:
    variance_factor: 0.629
    scale_exponent: 0.471
    frames: 451
    far_frames: 123
  BRISK:
    variance_factor: 2.551
    scale_exponent: 0.404
    frames: 451
    far_frames: 209
flight_tuned_on:
- hover_rotate
- z_sweep
- envelope
flight_algorithms:
  SIFT:
    variance_factor: 1.506
    scale_exponent: 3.15
    frames: 603
    far_frames: 458
  SURF:
    variance_factor: 1.624
    scale_exponent: 0.61
    frames: 603
    far_frames: 437
  USURF:
    variance_factor: 1.421
    scale_exponent: 0.856
    frames: 579
    far_frames: 449
  ORB:
    variance_factor: 1.542
    scale_exponent: 0.487
    frames: 603
    far_frames: 427
  AKAZE:
    variance_factor: 2.538
    scale_exponent: 0.534
    frames: 603
    far_frames: 410
  BRISK:
    variance_factor: 3.646
    scale_exponent: 1.252
    frames: 603
    far_frames: 452
