"""Map-anchored tracking: a fix's inliers, with their map coordinates, followed into later frames.

After a fix, its inlier points keep the map pixels they were matched to; only their frame
positions are followed, frame to frame, by pyramidal Lucas–Kanade (Bouguet 2001, "Pyramidal
implementation of the affine Lucas Kanade feature tracker", as OpenCV implements it) with a
forward–backward check (Kalal, Mikolajczyk & Matas 2010, "Forward-backward error: automatic
detection of tracking failures"): a point tracked forward and then back must land within
`TrackingConfig.forward_backward_px` of where it started. A tracked frame's homography comes
from the tracked points and their map pixels directly, so poses do not chain from frame to
frame: what drifts is only each point's tracking error, and a re-anchor (a detection) resets
it. The track asks for one when too few points are left, when too small a share of the
anchored ones survives, or when `TrackingConfig.reanchor_every` frames have passed; and a frame
is not tracked at all when the prior predicts a step from the last fix that Lucas–Kanade's
translational window does not follow well (`is_trackable_step`: a change of scale or heading
beyond `TrackingConfig.max_scale_step` or `max_turn_deg`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.rigid_transform import FloatArray, RigidTransform


@dataclass(frozen=True)
class TrackingConfig:
    """Settings of the map-anchored track.

    Attributes
    ----------
    reanchor_every : int
        Frames tracked after an anchor before a detection re-anchors (the minimum rate).
    min_points : int
        Fewest tracked points a frame is localized from.
    min_kept_share : float
        Smallest share of the anchored points still tracked.
    forward_backward_px : float
        Largest forward–backward error of a kept point, pixels.
    window_px : int
        Side of Lucas–Kanade's window, pixels.
    pyramid_levels : int
        Levels of its image pyramid above the frame.
    max_scale_step, max_turn_deg : float
        Largest predicted change of height (a share) and of heading (degrees) from the last
        fix to the frame that is tracked rather than detected.

    """

    reanchor_every: int = 10
    min_points: int = 30
    min_kept_share: float = 0.4
    forward_backward_px: float = 0.5
    window_px: int = 21
    pyramid_levels: int = 3
    max_scale_step: float = 0.03
    max_turn_deg: float = 5.0

    def __post_init__(self) -> None:
        """Refuse settings outside their ranges."""
        if self.reanchor_every < 1 or self.min_points < 4:
            raise ValueError('reanchor_every must be ≥ 1 and min_points ≥ 4')
        if not 0.0 <= self.min_kept_share <= 1.0:
            raise ValueError(f'min_kept_share must be in [0, 1], got {self.min_kept_share}')
        if not self.forward_backward_px > 0.0 or self.window_px < 3 or self.pyramid_levels < 0:
            raise ValueError('forward_backward_px must be > 0, window_px ≥ 3, '
                             'pyramid_levels ≥ 0')
        if not (self.max_scale_step > 0.0 and self.max_turn_deg > 0.0):
            raise ValueError('max_scale_step and max_turn_deg must be > 0')


def is_trackable_step(T_last: RigidTransform, T_next: RigidTransform,
                      config: TrackingConfig) -> bool:
    """Whether a step from camera pose ``T_last`` to ``T_next`` is small enough to track."""
    height_last, height_next = float(T_last.t[2]), float(T_next.t[2])
    if not (height_last > 0 and height_next > 0):
        return False
    if abs(math.log(height_next / height_last)) > math.log1p(config.max_scale_step):
        return False
    relative = T_last.R.T @ T_next.R
    turn = math.degrees(math.acos(float(np.clip((np.trace(relative) - 1) / 2, -1.0, 1.0))))
    return turn <= config.max_turn_deg


class AnchoredPoints:
    """The points of the last anchor still tracked: frame pixels now, map pixels for good."""

    def __init__(self, config: TrackingConfig | None = None) -> None:
        self.config = config or TrackingConfig()
        self._gray: NDArray[np.uint8] | None = None
        self._frame_xy = np.zeros((0, 2), np.float32)
        self._map_xy = np.zeros((0, 2), np.float64)
        self._anchored = 0
        self._since_anchor = 0

    @property
    def active(self) -> bool:
        """Whether there are points to follow."""
        return self._gray is not None

    @property
    def frames_since_anchor(self) -> int:
        """Frames tracked since the last anchor."""
        return self._since_anchor

    def anchor(self, gray: NDArray[np.uint8], frame_xy: FloatArray, map_xy: FloatArray) -> None:
        """Start following ``frame_xy`` (pixels of ``gray``), matched to ``map_xy``."""
        if len(frame_xy) < self.config.min_points:
            self.reset()
            return
        self._gray = gray
        self._frame_xy = np.asarray(frame_xy, np.float32).reshape(-1, 2)
        self._map_xy = np.asarray(map_xy, np.float64).reshape(-1, 2)
        self._anchored = len(frame_xy)
        self._since_anchor = 0

    def reset(self) -> None:
        """Drop the points (the next frame needs a detection)."""
        self._gray = None
        self._frame_xy = np.zeros((0, 2), np.float32)
        self._map_xy = np.zeros((0, 2), np.float64)
        self._anchored = 0
        self._since_anchor = 0

    def follow(self, gray: NDArray[np.uint8]) -> tuple[FloatArray, FloatArray] | None:
        """Track the points into ``gray``; their frame pixels there and their map pixels.

        None (and the points dropped) when a re-anchor is due: no points, a frame of another
        size, too few or too small a share left, or `TrackingConfig.reanchor_every` frames
        since the anchor.
        """
        config = self.config
        previous = self._gray
        if (previous is None or previous.shape != gray.shape
                or self._since_anchor >= config.reanchor_every):
            self.reset()
            return None
        window = (config.window_px, config.window_px)
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
        start = self._frame_xy.reshape(-1, 1, 2)
        forward, ok_forward, _ = cv2.calcOpticalFlowPyrLK(
            previous, gray, start, None, winSize=window, maxLevel=config.pyramid_levels,
            criteria=criteria)
        back, ok_back, _ = cv2.calcOpticalFlowPyrLK(
            gray, previous, forward, None, winSize=window, maxLevel=config.pyramid_levels,
            criteria=criteria)
        height, width = gray.shape
        moved = forward.reshape(-1, 2)
        error = np.linalg.norm(back.reshape(-1, 2) - self._frame_xy, axis=1)
        keep = ((ok_forward.ravel() == 1) & (ok_back.ravel() == 1)
                & (error <= config.forward_backward_px)
                & (moved[:, 0] >= 0) & (moved[:, 0] <= width - 1)
                & (moved[:, 1] >= 0) & (moved[:, 1] <= height - 1))
        kept = int(keep.sum())
        if kept < max(config.min_points, config.min_kept_share * self._anchored):
            self.reset()
            return None
        self._gray = gray
        self._frame_xy = moved[keep].astype(np.float32)
        self._map_xy = self._map_xy[keep]
        self._since_anchor += 1
        return self._frame_xy.astype(np.float64), self._map_xy.copy()

    def keep_only(self, mask: NDArray[np.bool_]) -> None:
        """Keep the points ``mask`` selects (the inliers of the tracked frame's homography)."""
        if self._gray is None or len(mask) != len(self._frame_xy):
            return
        if int(np.sum(mask)) < self.config.min_points:
            self.reset()
            return
        self._frame_xy = self._frame_xy[mask]
        self._map_xy = self._map_xy[mask]
