"""When a localized frame counts as correct, or as a false fix: the thresholds of every evaluation.

A *false fix* is a frame reported as localized whose pose is more than `FALSE_FIX_POSITION_REL`
of the height or `FALSE_FIX_ROTATION_DEG` off: a pose a flight controller would have trusted.
"""

from __future__ import annotations

from feature_localizer.core import covariance_calibration

#: A pose is correct within this share of the camera's height above the map plane ...
CORRECT_POSITION_REL = 0.02
#: ... and this rotation error (degrees).
CORRECT_ROTATION_DEG = 2.0


#: A localized pose this far off (share of the height, or degrees of rotation) is a false fix.
FALSE_FIX_POSITION_REL = 0.05
FALSE_FIX_ROTATION_DEG = 5.0
#: χ² quantile of 95 % for 3 degrees of freedom: the 95 % position ellipsoid (defined where the
#: covariance is calibrated).
CHI2_3DOF_95 = covariance_calibration.CHI2_3DOF_95


def is_false_fix(position_rel_height: float | None, rotation_deg: float | None) -> bool:
    """Whether a localized frame with these errors (None: no truth) is a false fix."""
    if position_rel_height is None or rotation_deg is None:
        return False
    return (position_rel_height > FALSE_FIX_POSITION_REL
            or rotation_deg > FALSE_FIX_ROTATION_DEG)


def is_correct(position_rel_height: float | None, rotation_deg: float | None = 0.0) -> bool:
    """Whether errors (None: not localized or no truth) are within the correct thresholds."""
    return (position_rel_height is not None and rotation_deg is not None
            and position_rel_height <= CORRECT_POSITION_REL
            and rotation_deg <= CORRECT_ROTATION_DEG)
