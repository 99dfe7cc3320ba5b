"""When a localized frame counts as correct: the thresholds every evaluation uses."""

from __future__ import annotations

#: A pose is correct within this share of the camera's height above the map plane ...
CORRECT_POSITION_REL = 0.02
#: ... and this rotation error (degrees).
CORRECT_ROTATION_DEG = 2.0


def is_correct(position_rel_height: float | None, rotation_deg: float | None = 0.0) -> bool:
    """Whether errors (None: not localized or no truth) are within the correct thresholds."""
    return (position_rel_height is not None and rotation_deg is not None
            and position_rel_height <= CORRECT_POSITION_REL
            and rotation_deg <= CORRECT_ROTATION_DEG)
