# Variance factors of the pose covariance (feature_localizer.core.covariance_calibration),
# fitted by: feature-localizer calibrate hover_rotate --algorithm SIFT SURF USURF ORB AKAZE BRISK --every 2
tuned_on: hover_rotate
variance_factors:
  SIFT: 2.252
  SURF: 1.067
  USURF: 1.187
  ORB: 1.058
  AKAZE: 1.0
  BRISK: 2.315
frames:
  SIFT: 361
  SURF: 361
  USURF: 45
  ORB: 361
  AKAZE: 361
  BRISK: 361
