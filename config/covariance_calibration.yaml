# Calibration of the pose covariance (feature_localizer.core.covariance_calibration),
# fitted by: feature-localizer calibrate hover_rotate z_sweep --algorithm SIFT SURF USURF ORB AKAZE BRISK --every 2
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
    scale_exponent: 0.284
    frames: 451
    far_frames: 200
  USURF:
    variance_factor: 0.835
    scale_exponent: 0.644
    frames: 135
    far_frames: 207
  ORB:
    variance_factor: 1.026
    scale_exponent: 0.575
    frames: 451
    far_frames: 103
  AKAZE:
    variance_factor: 0.629
    scale_exponent: 0.43
    frames: 451
    far_frames: 97
  BRISK:
    variance_factor: 2.551
    scale_exponent: 0.406
    frames: 451
    far_frames: 208
