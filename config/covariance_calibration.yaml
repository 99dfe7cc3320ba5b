# Calibration of the pose covariance (feature_localizer.core.covariance_calibration),
# frame mode (algorithms) fitted by: feature-localizer calibrate hover_rotate z_sweep --algorithm SIFT SURF USURF ORB AKAZE BRISK --every 2
# flight mode (flight_algorithms) fitted by: feature-localizer calibrate hover_rotate z_sweep envelope --algorithm SIFT SURF USURF ORB AKAZE BRISK --every 2 --mode flight (with the scale floor; frame mode's fits predate it)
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
    variance_factor: 1.653
    scale_exponent: 0.649
    scale_floor: 0.00051
    frames: 603
    far_frames: 458
  SURF:
    variance_factor: 1.637
    scale_exponent: 0.0
    scale_floor: 0.000351
    frames: 603
    far_frames: 440
  USURF:
    variance_factor: 1.154
    scale_exponent: 0.0
    scale_floor: 0.000476
    frames: 579
    far_frames: 449
  ORB:
    variance_factor: 1.033
    scale_exponent: 0.005
    scale_floor: 0.000509
    frames: 603
    far_frames: 422
  AKAZE:
    variance_factor: 3.009
    scale_exponent: 0.0
    scale_floor: 8.58e-05
    frames: 603
    far_frames: 412
  BRISK:
    variance_factor: 1.596
    scale_exponent: 0.298
    scale_floor: 0.000739
    frames: 603
    far_frames: 455
