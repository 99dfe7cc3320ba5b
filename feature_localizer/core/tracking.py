"""Map-anchored tracking: a fix's inliers, with their map coordinates, followed into later frames.

After a fix, its inlier points keep the map pixels the fix puts them at; only their frame
positions are followed, by pyramidal Lucas–Kanade (Bouguet 2001, "Pyramidal implementation of
the affine Lucas Kanade feature tracker", as OpenCV implements it) with a forward–backward
check (Kalal, Mikolajczyk & Matas 2010, "Forward-backward error: automatic detection of
tracking failures"): a point tracked forward and then back must land within
`TrackingConfig.forward_backward_px` of where it started. Every frame is tracked from the
anchor frame, warped towards it by the homography the prior predicts (or an earlier frame's
warp, while the two differ by little more than a shift), never from the frame before: a tracked
frame's homography comes from the tracked points and their map pixels directly, so nothing
chains from frame to frame, and a point's error is one tracking error against the anchor; the
warped anchor is brought to the frame's exposure first (`gain_matched`). A detection re-anchors
the track when too small a share of the anchored points survives, when their spread has
shrunk, when `TrackingConfig.reanchor_every` frames have passed, after a gap in the stream,
and when the prior predicts a step from the last fix too large to follow (`is_trackable_step`:
a change of scale or attitude beyond `TrackingConfig.max_scale_step` or `max_turn_deg`); the
points are dropped when too few follow into a frame. When the prior is unsure of where the
frame went (after a slow detection: no velocity, or a yaw turn it could not foresee), the
shift and turn between the warped anchor and the frame are measured first (`image_motion`) and
taken out of the warp.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.footprint import apply_homography, frame_corners
from feature_localizer.core.image_array import ImageArray
from feature_localizer.core.integrity import halved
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
        Smallest share of a frame's points that must follow into it, of those its prediction
        puts inside it (a point that left the view was not lost by the tracker); with fewer,
        the frame is not tracked (`flight.FlightLocalizer` detects it in order and drops the
        points; re-anchoring in the background, it fails the frame alone and goes on from the
        same anchor). A point that fails in a frame (a blur, a shadow) is tried again in the
        next: each frame is tracked from the anchor, so nothing of the frame before is
        needed. Only a homography's outliers are dropped; once fewer than this share of all
        the anchored points in view are left, a re-anchor is due (`wants_anchor`) and the
        frame is still tracked. Until 2026-12-24 a point that failed once was dropped for
        good, at 0.4: a shaking camera's blurred frames thinned the track in a few frames.
        Side by side in order (2026-12-24; frames tracked, and their position RMSE against
        the same frames detected): meadow_30hz_shaky, SIFT, 636 → 841 tracked, 2.9 → 7.7 ×
        frame mode; ORB 742 → 860; survey_30hz_shaky, SIFT 791 → 846, ORB 812 → 851. Kept,
        at 0.4, ORB on the meadow tracked 794; at 0.3, 839. The frames where only 20–40 %
        follow are blurred and tracked less accurately (SIFT on survey_30hz_shaky, tracked
        against their anchor: 0.06 % of height apart with 200–400 inliers, 0.16 with
        120–200, 0.34 with 60–120): tracked RMSE 0.106 → 0.148 % there, 1.6 → 2.2 × the same
        frames detected. They are posed with their wider covariance, where at 0.4 a node
        gave them no pose (`flight.FlightLocalizer._tracked`).
    forward_backward_px : float
        Largest forward–backward error of a kept point, pixels.
    window_px : int
        Side of Lucas–Kanade's window, pixels. 19 rather than OpenCV's 21: the warp of the
        anchor by the prediction leaves motion of a pixel or less; what the window must hold
        is texture enough through a frame's motion blur. It was 11 from 2026-12-20 (then the
        more accurate on survey_30hz and envelope), 15 from the morning of 2026-12-25 (once a
        point that misses a frame is tried again and re-anchors are fused with the track, the
        more accurate on the shaking flights), and 19 since a 1280 × 720 camera's shaking
        flight (`survey_720p_shaky`, rendered that day with two more seeds) tracked SIFT's
        poses at 1.86, 1.21 and 1.42 × the same frames detected with 15 px. Side by side in
        order (2026-12-25; tracked RMSE against the same frames detected, 15 → 19 px): that
        flight SIFT 1.86 → 1.35, 1.21 → 1.02, 1.42 → 0.87 ×, ORB 1.13 → 1.04, 1.24 → 0.80,
        1.11 → 0.78 ×; survey_30hz_shaky SIFT 1.40 → 0.92, ORB 1.10 → 1.01; meadow_30hz_shaky
        SIFT 1.13 → 0.98, ORB 0.89 → 0.91; survey_30hz SIFT 1.24 → 1.19, ORB 0.73 → 0.85;
        hover_rotate SIFT 0.91 → 0.84, ORB 0.48 both; envelope SIFT 1.21 → 1.28, ORB 0.93 →
        0.94; every run as often correct, none with a false fix. (17 px gave survey_30hz's
        SIFT 1.72 ×, in the middle of the two: which frames anchor moves a run's ratio by up
        to ±0.4.) The window's pixels cost Lucas–Kanade about their number (19² / 15², 1.6 ×);
        on the shaking flights that is a small part of a tracked frame.
    pyramid_levels : int
        Most levels of its image pyramid above the frame. A frame is tracked on the fewest
        whose reach (`AnchoredPoints.reach_px`) is `motion_margin` times the motion the last
        tracked frame's points made from where they were predicted, and on all of them again
        if too few points follow.
    motion_margin : float
        See ``pyramid_levels``; 0: always all levels.
    max_scale_step, max_turn_deg : float
        Largest predicted change of height (a share) and of attitude (degrees) from the last
        fix to the frame that is tracked rather than detected. Any turn, by default: an
        unsure prior's turn is measured before the points are followed (`image_motion`); on
        survey_30hz's 180° turns, 15° sent three frames in a row to a detection.
    max_points : int
        Most points an anchor keeps (spread over the frame): a tracked frame's cost grows
        with them, its accuracy hardly beyond a few hundred.
    min_spread_share : float
        A tracked frame whose inliers spread over less than this share of the first tracked
        frame's (`integrity.inlier_spread`: the points drift to one side as the view moves
        on, and the pose's accuracy with them) asks for a re-anchor at the next frame.
    max_gap_s : float
        A frame more than this after the last fix (a gap in the stream, or every n-th
        frame evaluated) is detected, not tracked. 1.5 s, not less: in a node the frame
        after a slow detection comes as long after it (a prior-aided SIFT detection took
        0.7 s in the graph on a busy two-core machine; at 0.5 s that frame was detected too,
        and the next, and no frame was tracked again: 40 poses of 901 at 1×), and so does
        the frame after the first fix's global search (0.5-1 s: at 1 s it was detected,
        16 more frames of the start-up without a pose).
    background : bool
        Re-anchor on a second thread while the old anchor's points are still followed
        (`flight.FlightLocalizer`), instead of detecting the frame a re-anchor falls due on.
    max_rewarp_distortion, max_rewarp_shift_px : float
        The anchor warped for an earlier frame is used again while what is left between that
        warp and the frame's prediction is a shift (at most ``max_rewarp_shift_px`` pixels,
        so that their mean brightness still compares) with a local distortion (turn, scale,
        shear: the spectral norm of its Jacobian less the identity, at the frame's corners
        and centre) of at most ``max_rewarp_distortion``: 0.02 moves the edge of a 19 px
        window by 0.19 px on any pyramid level. Lucas–Kanade then starts each point at its
        predicted place, from where the anchor's content is in that warp
        (`AnchoredPoints.follow`). 0: the anchor is warped for every frame. Side by side
        (ORB, 2026-12-24), against warping every frame: survey_30hz 5.97 against 5.44 ×
        frame mode, tracked RMSE 0.087 against 0.105 % of height (1.05 and 1.28 × the same
        frames detected); the unseen 30 Hz flight 5.86 against 5.33 ×, 0.106 against
        0.105 %. 0.01 and 16 px saved half as much; 0.04 and 64 px no more, less accurately.
    max_anchor_sigma_rel_height : float
        A fix whose position σ (its covariance's worst direction) is over this share of its
        height anchors provisionally (`AnchoredPoints.anchor`): the next frame is detected
        again rather than tracked from it, since a tracked frame carries its anchor's error
        (on survey_30hz_shaky, ORB: the tracked stretches' errors and their anchors'
        correlated 0.93). There, the four anchors of 75 with σ over 0.2 % (motion-blurred
        frames, 62–366 inliers) were 0.29–1.6 % off, the others at most 0.42 %; one 0.95 %
        off was carried for 16 frames. Side by side (ORB, 2026-12-24): tracked RMSE 0.164
        against 0.211 % of height, one detection more in 900 frames; no anchor that weak on
        survey_30hz or the unseen 30 Hz flight.

    """

    reanchor_every: int = 60
    min_points: int = 30
    min_kept_share: float = 0.2
    forward_backward_px: float = 0.5
    window_px: int = 19
    pyramid_levels: int = 2
    motion_margin: float = 3.0
    max_scale_step: float = 0.1
    max_turn_deg: float = 180.0
    max_points: int = 300
    min_spread_share: float = 0.7
    max_gap_s: float = 1.5
    background: bool = False
    max_rewarp_distortion: float = 0.02
    max_rewarp_shift_px: float = 32.0
    max_anchor_sigma_rel_height: float = 0.002

    def __post_init__(self) -> None:
        """Refuse settings outside their ranges."""
        if self.reanchor_every < 1 or self.min_points < 4:
            raise ValueError('reanchor_every must be ≥ 1 and min_points ≥ 4')
        if self.max_points < self.min_points:
            raise ValueError(f'max_points ({self.max_points}) must be ≥ min_points '
                             f'({self.min_points})')
        for name in ('min_kept_share', 'min_spread_share'):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f'{name} must be in [0, 1], got {getattr(self, name)}')
        if (not self.forward_backward_px > 0.0 or self.window_px < 3 or self.pyramid_levels < 0
                or not self.motion_margin >= 0.0):
            raise ValueError('forward_backward_px must be > 0, window_px ≥ 3, '
                             'pyramid_levels ≥ 0 and motion_margin ≥ 0')
        if not (self.max_scale_step > 0.0 and self.max_turn_deg > 0.0
                and self.max_gap_s > 0.0):
            raise ValueError('max_scale_step, max_turn_deg and max_gap_s must be > 0')
        if not (self.max_rewarp_distortion >= 0.0 and self.max_rewarp_shift_px >= 0.0):
            raise ValueError('max_rewarp_distortion and max_rewarp_shift_px must be ≥ 0')
        if not self.max_anchor_sigma_rel_height > 0.0:
            raise ValueError('max_anchor_sigma_rel_height must be > 0, got '
                             f'{self.max_anchor_sigma_rel_height:g}')


#: Flight mode's tracking unless told otherwise (`FlightConfig`, `evaluation.run.evaluate`).
DEFAULT_TRACKING = TrackingConfig()


def percentile_95(values: FloatArray) -> float:
    """Return the 95th percentile of ``values`` (not empty), as `numpy.percentile` does.

    Sorted and read off: `numpy.percentile` took 0.2 ms on a tracked frame's 300 values.
    """
    ordered = np.sort(np.asarray(values, np.float64).ravel())
    position = 0.95 * (len(ordered) - 1)
    low = int(position)
    high = min(low + 1, len(ordered) - 1)
    return float(ordered[low] + (ordered[high] - ordered[low]) * (position - low))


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
    """The points of the last anchor: frame pixels in the last frame, map pixels for good.

    Each frame is tracked from the anchor frame itself, not from the frame before: the anchor
    is warped by the frame's prediction (anchor → frame), so Lucas–Kanade measures only the
    prediction's error, and rotation or scale that built up since the anchor is taken out by
    the warp. A point's error is therefore one tracking error against the anchor, not a sum
    over the frames in between. A warp serves the next frames too while what is left between
    it and their prediction is nearly a shift (`TrackingConfig.max_rewarp_distortion`). A
    point that misses a frame is tried again in the next (`TrackingConfig.min_kept_share`).
    """

    def __init__(self, config: TrackingConfig | None = None) -> None:
        self.config = config or TrackingConfig()
        self._anchor_gray: NDArray[np.uint8] | None = None
        self._anchor_xy = np.zeros((0, 2), np.float64)
        self._map_xy = np.zeros((0, 2), np.float64)
        self._frame_xy = np.zeros((0, 2), np.float64)
        self._to_last: FloatArray | None = np.eye(3)  # anchor → last tracked (`_anchor_to_last`)
        self._anchor_to_map = np.eye(3)
        self._anchored_xy = np.zeros((0, 2), np.float64)  # every point the anchor kept
        self._seen = np.zeros(0, np.bool_)  # which points followed into the last tracked frame
        self._since_anchor = 0
        self._first_spread: float | None = None
        self._due = False
        self._soon = False
        self._motion_px: float | None = None  # the last tracked frame's, from its prediction
        self._counted_from = 0  # `_since_anchor` when the minimum rate's count started (`settle`)
        #: the anchor's last warp: anchor → its pixels, and the image (`_warped`)
        self._last_warp: tuple[FloatArray, NDArray[np.uint8]] | None = None
        #: the anchor at the resolution motion is measured at (`_motion_left`), once needed
        self._anchor_reduced: NDArray[np.uint8] | None = None

    @property
    def active(self) -> bool:
        """Whether there are points to follow."""
        return self._anchor_gray is not None

    @property
    def frames_since_anchor(self) -> int:
        """Frames tracked since the last anchor."""
        return self._since_anchor

    @property
    def wants_anchor(self) -> bool:
        """Whether a re-anchor is due though the points still follow.

        `TrackingConfig.reanchor_every` frames have passed, the spread has fallen
        (`keep_inliers`), the points have thinned out (`TrackingConfig.min_kept_share`) or
        missed a frame (`follow`), a frame failed for its own fault (`ask_anchor`), or the
        anchor is provisional (`anchor`). Done in order, the frame is then detected; in the
        background, it is tracked while it is detected.
        """
        return self.active and (self._due or self._since_anchor - self._counted_from
                                >= self.config.reanchor_every)

    @property
    def wants_anchor_soon(self) -> bool:
        """Whether a re-anchor will soon be due: a background re-anchor starts then.

        Half of `TrackingConfig.reanchor_every` has passed, or the spread has fallen halfway
        to `TrackingConfig.min_spread_share`: the detection's result is then there about when
        the re-anchor falls due, instead of the frames meanwhile being tracked from a worn
        anchor (a SIFT detection takes about ten frames of a 30 Hz camera).
        """
        return self.active and (self.wants_anchor or self._soon
                                or self._since_anchor - self._counted_from
                                >= max(1, self.config.reanchor_every // 2))

    def anchor(self, gray: NDArray[np.uint8], frame_xy: FloatArray,
               frame_to_map: FloatArray, provisional: bool = False) -> None:
        """Start following ``frame_xy`` (pixels of ``gray``, a fix's inliers).

        ``frame_to_map`` is the fix's homography (``gray``'s pixels → map pixels, from its
        refined pose). Each point's map pixel is where it puts the point, not the map
        keypoint it was matched to: the fix rests on all its inliers, so a tracked frame
        carries the fix's error (`flight.FlightLocalizer` adds the fix's covariance to its
        own) and not each kept match's keypoint error again. At most
        `TrackingConfig.max_points` are kept, spread over the frame (`spread_subset`).
        A ``provisional`` anchor (a rougher fix's) wants a re-anchor at once
        (`wants_anchor`): in order, the next frame is detected; in the background, it is
        tracked while it is detected.
        """
        frame_xy = np.asarray(frame_xy, np.float64).reshape(-1, 2)
        if len(frame_xy) < self.config.min_points:
            self.reset()
            return
        kept = spread_subset(frame_xy, (gray.shape[1], gray.shape[0]), self.config.max_points)
        self._anchor_gray = gray
        self._anchor_xy = frame_xy[kept]
        self._map_xy = apply_homography(frame_to_map, self._anchor_xy)
        self._frame_xy = self._anchor_xy.copy()
        self._to_last = np.eye(3)
        self._anchor_to_map = np.asarray(frame_to_map, np.float64)
        self._anchored_xy = self._anchor_xy.copy()
        self._seen = np.ones(len(self._anchor_xy), np.bool_)
        self._since_anchor = 0
        self._first_spread = None
        self._due = provisional
        self._soon = False
        self._motion_px = None
        self._counted_from = 0
        self._last_warp = None
        self._anchor_reduced = None

    def ask_anchor(self) -> None:
        """Want a re-anchor (`wants_anchor`), the points still followed meanwhile."""
        self._due = self.active

    def settle(self) -> None:
        """Go on from this anchor: the re-anchor it wanted failed (a blurred or bare frame).

        A provisional anchor is taken as it is; the next re-anchor falls due when the spread
        falls (`keep_inliers`) or `TrackingConfig.reanchor_every` more frames have passed.
        """
        self._due = False
        self._soon = False
        self._counted_from = self._since_anchor

    def reset(self) -> None:
        """Drop the points (the next frame needs a detection)."""
        self._anchor_gray = None
        self._anchor_xy = np.zeros((0, 2), np.float64)
        self._map_xy = np.zeros((0, 2), np.float64)
        self._frame_xy = np.zeros((0, 2), np.float64)
        self._to_last = np.eye(3)
        self._anchor_to_map = np.eye(3)
        self._anchored_xy = np.zeros((0, 2), np.float64)
        self._seen = np.zeros(0, np.bool_)
        self._since_anchor = 0
        self._first_spread = None
        self._due = False
        self._soon = False
        self._motion_px = None
        self._counted_from = 0
        self._last_warp = None
        self._anchor_reduced = None

    def reach_px(self, levels: int | None = None) -> float:
        """How far off a prediction Lucas–Kanade recovers from, frame pixels.

        Half its window at the top of a pyramid of ``levels`` (default: all of them).
        """
        top = self.config.pyramid_levels if levels is None else levels
        return float(self.config.window_px / 2 * 2 ** top)

    def levels_needed(self) -> int:
        """Pyramid levels for the next frame: the fewest that reach far enough.

        Far enough is `TrackingConfig.motion_margin` times the 95th percentile of how far the
        last tracked frame's points moved from where the prediction put them (the prediction
        misses the next frame by about as much: survey_30hz, 0.2 px in median); all levels
        for the first frame after an anchor, or with a margin of 0. Each level costs as much
        as the frame itself (OpenCV iterates every point on each): at the frame alone, a
        frame's two Lucas–Kanade calls took 2.2 ms against 4.3 on all three levels (300
        points, 11 px window; 3.7 against 7.0 with 15 px).
        """
        config = self.config
        if self._motion_px is None or config.motion_margin == 0.0:
            return config.pyramid_levels
        needed = config.motion_margin * self._motion_px
        return next((levels for levels in range(config.pyramid_levels)
                     if self.reach_px(levels) >= needed), config.pyramid_levels)

    def follow(self, gray: NDArray[np.uint8], predicted_to_map: FloatArray | None = None,
               search_px: float = 0.0, search_deg: float = 0.0
               ) -> tuple[FloatArray, FloatArray] | None:
        """Track the points into ``gray``; their frame pixels there and their map pixels.

        ``predicted_to_map`` (``gray``'s pixels → map pixels, as a prior predicts it) warps
        the anchor towards ``gray`` before tracking; without it, the last tracked frame's
        homography does. ``search_px`` and ``search_deg``: how far off the prediction may be,
        frame pixels and degrees of heading (3 σ); beyond `reach_px` or `LUCAS_KANADE_TURN_DEG`,
        the shift (and turn) left between the warped anchor and ``gray`` is measured first
        (`image_motion`) and taken out. So it is when the last frame's prediction missed by
        more than Lucas–Kanade recovers from reliably (`_missed_beyond_reach`: a shaking
        camera, which no constant-velocity prior foresees), and, once, when the points do not
        follow from the prediction. Otherwise the last frame's warp is used again when it is
        near enough (`TrackingConfig.max_rewarp_distortion`). None when they cannot be
        followed: the points dropped when there are none, for a frame of another size, or
        (without a prediction) points left on one line; kept, with a re-anchor due, when too
        few or too small a share follow into ``gray`` (the caller drops them or tries the
        next frame). A re-anchor that is only due (`wants_anchor`) does not stop them.
        """
        anchor = self._anchor_gray
        if anchor is None or anchor.shape != gray.shape:
            self.reset()
            return None
        guess = (self._anchor_to_last() if predicted_to_map is None
                 else np.linalg.solve(predicted_to_map, self._anchor_to_map))
        if guess is None:  # the points left say nothing of where the anchor went
            self.reset()
            return None

        turn = search_deg > LUCAS_KANADE_TURN_DEG
        # the prediction may be off beyond the pyramid: the prior says so, or the last one was
        unsure = search_px > self.reach_px() or self._missed_beyond_reach()
        predicted = apply_homography(guess, self._anchor_xy)
        followed = self._followed(gray, guess, predicted, turn, unsure)
        if followed is None and not (turn or unsure):
            # it was: measure, then follow
            followed = self._followed(gray, guess, predicted, False, True)
        if followed is None:  # the frame's fault (a blur) or the anchor's: the caller decides
            self.ask_anchor()
            return None
        moved, keep, thinned = followed
        self._due = self._due or thinned
        self._to_last = None  # fitted when a frame comes without a prediction
        self._frame_xy[keep] = moved[keep]
        self._seen = keep  # a point that missed this frame is tried again in the next
        self._since_anchor += 1
        self._motion_px = percentile_95(np.linalg.norm(moved[keep] - predicted[keep], axis=1))
        return self._frame_xy[self._seen].copy(), self._map_xy[self._seen].copy()

    def _missed_beyond_reach(self) -> bool:
        """Whether the last tracked frame's prediction missed by more than the pyramid holds.

        Its points' motion from their predicted places (`levels_needed`), over
        `RELIABLE_REACH_SHARE` of `reach_px` on all levels: the next frame's is likely to.
        """
        return (self._motion_px is not None
                and self._motion_px > RELIABLE_REACH_SHARE * self.reach_px())

    def _followed(self, gray: NDArray[np.uint8], guess: NDArray[np.floating[Any]],
                  predicted: FloatArray, turn: bool, measure: bool
                  ) -> tuple[FloatArray, NDArray[np.bool_], bool] | None:
        """Track the points into ``gray`` from the anchor warped by ``guess``.

        ``predicted``: where ``guess`` puts the points (their start, unless a motion is
        measured and taken out). With ``turn`` or ``measure``, the turn and shift left
        between the warped anchor and ``gray`` are measured first (`image_motion`) and taken
        out, on all pyramid levels; else the last warp is used again when near enough, on
        the levels needed. The points' pixels in ``gray``, which to keep (`_lucas_kanade`),
        and whether they have thinned to under `TrackingConfig.min_kept_share` of the
        anchored points in view (a re-anchor is then due); None when too few of this frame's
        follow (`TrackingConfig.min_points`, `TrackingConfig.min_kept_share` of those
        predicted in view).
        """
        config = self.config
        height, width = gray.shape
        if turn or measure:
            motion = self._motion_left(guess, gray, turn)
            if motion is not None:
                guess = motion @ guess
                predicted = apply_homography(guess, self._anchor_xy)
            warped, earlier = self._warped(guess, width, height, reuse=False)
        else:
            warped, earlier = self._warped(guess, width, height, reuse=True)
        warped = gain_matched(warped, gray)  # the exposure may have changed since the anchor
        start = predicted.astype(np.float32).reshape(-1, 1, 2)
        template = (start if earlier is None else apply_homography(
            earlier, self._anchor_xy).astype(np.float32).reshape(-1, 1, 2))
        least = max(config.min_points,
                    config.min_kept_share * int(_inside(predicted, gray).sum()))
        levels = config.pyramid_levels if turn or measure else self.levels_needed()
        moved, keep = self._lucas_kanade(warped, gray, template, start, levels)
        if int(keep.sum()) < least and levels < config.pyramid_levels:
            moved, keep = self._lucas_kanade(warped, gray, template, start,
                                             config.pyramid_levels)
        if int(keep.sum()) < least:
            return None
        anchored = int(_inside(apply_homography(np.asarray(guess, np.float64),
                                                self._anchored_xy), gray).sum())
        thinned = int(keep.sum()) < config.min_kept_share * anchored
        return moved, keep, thinned

    def _motion_left(self, guess: NDArray[np.floating[Any]], gray: NDArray[np.uint8],
                     turn: bool) -> FloatArray | None:
        """Return the shift (and turn) left between the anchor warped by ``guess`` and ``gray``.

        `image_motion` at `MOTION_HALVINGS`: the anchor is reduced once (kept until
        the next anchor) and warped at that resolution, not warped at the frame's and then
        reduced. That is the same up to the order of a blur and a warp near a similarity,
        and the warp has a sixteenth of the pixels: the warp and the reductions took 0.09
        against 0.49 ms at 640 × 512, 0.24 against 1.36 at 1280 × 720 (median of 300 calls,
        2026-12-25). The anchor is warped at the frame's resolution only for Lucas–Kanade,
        after the motion is taken out.
        """
        assert self._anchor_gray is not None
        if self._anchor_reduced is None:
            self._anchor_reduced = reduced(self._anchor_gray, MOTION_HALVINGS)
        frame = reduced(gray, MOTION_HALVINGS)
        to_full = np.diag([2.0 ** MOTION_HALVINGS, 2.0 ** MOTION_HALVINGS, 1.0])
        warped = cv2.warpPerspective(self._anchor_reduced,
                                     np.linalg.solve(to_full, guess @ to_full),
                                     (frame.shape[1], frame.shape[0]), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_REPLICATE)
        return image_motion(np.asarray(warped, np.uint8), frame, MOTION_HALVINGS,
                            (gray.shape[1], gray.shape[0]), turn)

    def _anchor_to_last(self) -> FloatArray | None:
        """Return the homography from the anchor frame to the last tracked one (the points).

        Fitted (least squares) only when it is asked for: flight mode warps every frame by
        its prior's prediction, and the fit cost a third of a millisecond a frame. None when
        the points are degenerate (on one line): there is then no homography to warp by.
        """
        if self._to_last is None:
            fitted: NDArray[Any] | None = cv2.findHomography(self._anchor_xy[self._seen],
                                                             self._frame_xy[self._seen],
                                                             0)[0]
            # None for degenerate points (OpenCV returns it, though typed otherwise)
            if fitted is None:
                return None
            self._to_last = np.asarray(fitted, np.float64)
        return self._to_last

    def _warped(self, guess: NDArray[np.floating[Any]], width: int, height: int, reuse: bool
                ) -> tuple[NDArray[np.uint8], FloatArray | None]:
        """Return the anchor warped for ``guess`` (anchor → frame pixels).

        And the earlier homography it was warped by, when it is the last warp, used again:
        with ``reuse``, if that is near enough (`rewarp_residual`,
        ``TrackingConfig.max_rewarp_*``). Else None: warped by ``guess``, and the warp kept.
        """
        config = self.config
        if reuse and self._last_warp is not None and config.max_rewarp_distortion > 0.0:
            earlier, warped = self._last_warp
            shift, distortion = rewarp_residual(earlier, guess, width, height)
            if shift <= config.max_rewarp_shift_px and distortion <= config.max_rewarp_distortion:
                return warped, earlier
        assert self._anchor_gray is not None
        warped = np.asarray(cv2.warpPerspective(self._anchor_gray, guess, (width, height),
                                                flags=cv2.INTER_LINEAR,
                                                borderMode=cv2.BORDER_REPLICATE), np.uint8)
        self._last_warp = (np.asarray(guess, np.float64), warped)
        return warped, None

    def _lucas_kanade(self, warped: NDArray[np.uint8], gray: NDArray[np.uint8],
                      template: NDArray[np.float32], start: NDArray[np.float32], levels: int
                      ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Track ``template`` (pixels of ``warped``) into ``gray`` on ``levels`` pyramid levels.

        From ``start``, their predicted places in ``gray`` (``template`` itself when
        ``warped`` is the anchor warped by the prediction). The points' pixels in ``gray``,
        and which of them to keep: tracked both ways, back within
        `TrackingConfig.forward_backward_px` of ``template``, and inside the frame.
        """
        config = self.config
        window = (config.window_px, config.window_px)
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, *LUCAS_KANADE_STOP)
        forward, ok_forward, _ = cv2.calcOpticalFlowPyrLK(
            warped, gray, template, start.copy(), winSize=window, maxLevel=levels,
            criteria=criteria, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        # back from where each went, less the offset between the two images' pixels
        back, ok_back, _ = cv2.calcOpticalFlowPyrLK(
            gray, warped, forward, forward - (start - template), winSize=window,
            maxLevel=levels, criteria=criteria, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        moved = forward.reshape(-1, 2).astype(np.float64)
        error = np.linalg.norm(back.reshape(-1, 2) - template.reshape(-1, 2), axis=1)
        keep = ((ok_forward.ravel() == 1) & (ok_back.ravel() == 1)
                & (error <= config.forward_backward_px) & _inside(moved, gray))
        return moved, keep

    def keep_inliers(self, mask: NDArray[np.bool_], spread: float | None) -> None:
        """Keep the points ``mask`` selects: the inliers of the tracked frame's homography.

        ``spread`` is theirs (`integrity.inlier_spread`); once it falls below
        `TrackingConfig.min_spread_share` of the first tracked frame's, the next frame is
        detected.
        """
        if self._anchor_gray is None or len(mask) != int(self._seen.sum()):
            return
        if int(np.sum(mask)) < self.config.min_points:
            self.reset()
            return
        if spread is not None:
            if self._first_spread is None:
                self._first_spread = spread
            share = spread / self._first_spread if self._first_spread > 0 else 1.0
            self._due = self._due or share < self.config.min_spread_share
            self._soon = self._soon or share < (1.0 + self.config.min_spread_share) / 2
        live = np.ones(len(self._seen), np.bool_)
        live[np.flatnonzero(self._seen)[~np.asarray(mask, np.bool_)]] = False  # outliers go
        self._anchor_xy = self._anchor_xy[live]
        self._map_xy = self._map_xy[live]
        self._frame_xy = self._frame_xy[live]
        self._seen = self._seen[live]


#: Share of `AnchoredPoints.reach_px` Lucas–Kanade recovers from reliably: on the orthophoto,
#: with an 11 px window, it kept ≥ 90 % of the points up to about 12 px off on 2 levels (reach
#: 22 px), 60 % at 25 px.
#: A frame after one whose prediction missed by more is measured first (`image_motion`).
#: Side by side on survey_30hz_shaky (SIFT, 2026-12-24): at 2/3 39.5 frames/s, 787 frames
#: tracked; at 1/3 43.9 and 802; only after a failed pass, 32.1 and 749. On survey_30hz 2/3
#: measured no frame first (ORB and SIFT tracked the same frames as without, as accurately);
#: 1/3 measured 6, and the anchors after them moved SIFT's tracked RMSE from 0.033 to 0.045 %
#: of height.
RELIABLE_REACH_SHARE = 2 / 3
#: Largest heading error of the prediction Lucas–Kanade follows through (a 19 px window
#: turned 5° moves its corners by 1.2 px); beyond it `AnchoredPoints.follow` measures
#: the turn first.
LUCAS_KANADE_TURN_DEG = 5.0
#: Lucas–Kanade's stop at each pyramid level: at most this many iterations, or an update
#: smaller than this, pixels. The anchor warped by the prediction leaves a motion of a pixel
#: or two, done in a few iterations. With 30 (OpenCV's) the median frame of `evaluate --mode
#: flight` over survey_30hz took 14.7 ms (ORB) and 14.0 (SIFT) against 10.7 and 12.0, and was
#: no more accurate (ORB 0.13 against 0.10 % of height, SIFT 0.05 both); 0.03 px: NEES 3.4.
LUCAS_KANADE_STOP = (10, 0.01)
#: Fewest of phase correlation's peak response (of 1) that `image_motion` takes as a motion:
#: two independent noise images gave up to 0.21 (20 pairs, both turns tried), frames of
#: survey_30hz 18 apart 0.29–0.96.
MIN_SHIFT_RESPONSE = 0.25
#: Times the images are halved (`reduced`) for `image_motion`: a shift up to a quarter of them.
MOTION_HALVINGS = 2


def _inside(xy: FloatArray, gray: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Which of the pixels ``xy`` lie inside ``gray``.

    A followed point outside is not kept (`AnchoredPoints._lucas_kanade`); the kept shares
    (`TrackingConfig.min_kept_share`) are of the points predicted inside the frame: those
    that left the view were not lost by the tracker, so a track is neither dropped nor
    re-anchored only because the camera moved on or turned (the spread falls then, and asks
    for a re-anchor).
    """
    height, width = gray.shape
    return np.asarray((xy[:, 0] >= 0) & (xy[:, 0] <= width - 1)
                      & (xy[:, 1] >= 0) & (xy[:, 1] <= height - 1), np.bool_)


def rewarp_residual(warped_by: FloatArray, guess: NDArray[np.floating[Any]], width: int,
                    height: int) -> tuple[float, float]:
    """Return what is left between an anchor warped by ``warped_by`` and one by ``guess``.

    Both 3 × 3, anchor → frame pixels; what is left is D = ``guess`` · ``warped_by``⁻¹, from
    the first warp's pixels to the second's. At the frame's (``width`` × ``height``) corners
    and centre: the largest shift |D(p) − p| (pixels), and the largest local distortion
    ‖J(p) − I‖₂, J being D's Jacobian there (its spectral norm: how much a unit step in
    any direction moves beyond a shift; a turn by θ gives about θ, a scale by s about
    |s − 1|). Infinite both when ``warped_by`` has no inverse; NaN when D sends one of the
    points to infinity (neither compares with a limit, so such a warp is never used again).
    """
    try:
        D = np.asarray(guess, np.float64) @ np.linalg.inv(np.asarray(warped_by, np.float64))
    except np.linalg.LinAlgError:
        return math.inf, math.inf
    points = np.vstack([frame_corners(width, height), [(width - 1.0) / 2, (height - 1.0) / 2]])
    mapped = apply_homography(D, points)
    w = points @ D[2, :2] + D[2, 2]
    shift = float(np.max(np.linalg.norm(mapped - points, axis=1)))
    # J[i, a, b] = (D[a, b] − mapped[i, a] · D[2, b]) / w[i], for a, b in x, y
    jacobians = (D[:2, :2] - mapped[:, :, None] * D[2, :2]) / w[:, None, None]
    distortion = float(np.max(np.linalg.norm(jacobians - np.eye(2), ord=2, axis=(1, 2))))
    return shift, distortion


def gain_matched(image: NDArray[np.uint8], like: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Return ``image`` scaled to the mean brightness of ``like``.

    Lucas–Kanade assumes that a point keeps its brightness (Lucas & Kanade 1981, "An iterative
    image registration technique with an application to stereo vision"); a camera's exposure
    and gain change that by a factor, which biases every point's measured motion along its
    gradient. Tracking against the anchor, that bias grew with the exposure change since the
    anchor (on survey_30hz's ±15 % gain: SIFT's tracked error from 0.03 to 0.14 % of the
    height over 60 frames). One gain for the whole frame, as an exposure change is, from
    the two means (the affine per-window model of Jin, Favaro & Soatto 2001, "Real-time feature
    tracking and outlier rejection with changes in illumination", is left to a camera whose
    light changes across the view).
    """
    mean = float(cv2.mean(image)[0])
    gain = float(cv2.mean(like)[0]) / mean if mean > 0 else 1.0
    return np.asarray(cv2.convertScaleAbs(image, alpha=gain, beta=0.0), np.uint8)


def reduced(image: ImageArray, halvings: int) -> NDArray[np.uint8]:
    """Return ``image`` `integrity.halved` ``halvings`` times.

    Pixel ``(x, y)`` of the result is centred on pixel ``2^halvings · (x, y)`` of ``image``.
    """
    small = np.asarray(image, np.uint8)
    for _ in range(halvings):
        small = halved(small)
    return small


def image_motion(before: ImageArray, after: ImageArray, halvings: int,
                 size: tuple[int, int], turn: bool = False) -> FloatArray | None:
    """Return the motion (3 × 3, pixels of images of ``size``) between two `reduced` ones.

    ``before`` and ``after`` are images of ``size`` (width, height) halved ``halvings`` times;
    the motion carries ``before``'s content to where ``after`` has it, in the full images'
    pixels. A shift, by phase correlation (Kuglin & Hines 1975, "The phase correlation image
    alignment method": the peak of the inverse transform of the normalised cross-power
    spectrum), under a Hann window against the edges' leakage; two halvings hold a shift up
    to a quarter of the image, and are cheap (0.5 ms at 160 × 120). With ``turn``, a turn
    about the image centre first: the spectra's magnitudes, which a shift leaves alone, are
    turned by as much, and their polar resampling turns that into a shift along the angle,
    measured by phase correlation too (Reddy & Chatterji 1996, "An FFT-based technique for
    translation, rotation, and scale-invariant image registration"; 2 ms at 120 × 120); a
    magnitude is the same turned by 180°, so both turns are tried and the one whose shift
    correlates best kept. None when the peak is too weak to be a motion
    (`MIN_SHIFT_RESPONSE`).
    """
    first, second = (np.asarray(image, np.float32) for image in (before, after))
    height, width = first.shape[:2]
    window = cv2.createHanningWindow((width, height), cv2.CV_32F)
    centre = ((width - 1) / 2, (height - 1) / 2)
    best: tuple[float, float, float, float] | None = None  # response, degrees, dx, dy
    for degrees in (_spectral_turns(first, second) if turn else (0.0,)):
        turned = (first if degrees == 0.0 else
                  cv2.warpAffine(first, cv2.getRotationMatrix2D(centre, degrees, 1.0),
                                 (width, height)))
        (dx, dy), response = cv2.phaseCorrelate(turned, second, window)
        if best is None or response > best[0]:
            best = (response, degrees, dx, dy)
    assert best is not None
    response, degrees, dx, dy = best
    if not response >= MIN_SHIFT_RESPONSE:
        return None
    factor = 2 ** halvings
    full_centre = ((size[0] - 1) / 2, (size[1] - 1) / 2)
    motion = np.vstack([cv2.getRotationMatrix2D(full_centre, degrees, 1.0), [0.0, 0.0, 1.0]])
    motion[:2, 2] += dx * factor, dy * factor
    return np.asarray(motion, np.float64)


def _spectral_turns(first: NDArray[np.float32], second: NDArray[np.float32]
                    ) -> tuple[float, float]:
    """Return the two turns (degrees, 180° apart) carrying ``first`` to ``second``.

    Measured on the central squares of the images: their windowed log spectra, centred,
    resampled to polar coordinates (rows: angle; columns: radius, without the lowest tenth,
    where the window leaks, and beyond half, where the corners' noise is), phase-correlated
    along the angle.
    """
    height, width = first.shape[:2]
    side = min(height, width)
    y0, x0 = (height - side) // 2, (width - side) // 2
    window = cv2.createHanningWindow((side, side), cv2.CV_32F)
    polar = []
    for image in (first, second):
        square = image[y0:y0 + side, x0:x0 + side] * window
        spectrum = np.log1p(np.abs(np.fft.fftshift(np.fft.fft2(square)))).astype(np.float32)
        resampled = cv2.warpPolar(spectrum, (side, side), (side / 2, side / 2), side / 2,
                                  cv2.WARP_POLAR_LINEAR)
        polar.append(np.ascontiguousarray(resampled[:, side // 10:side // 2]))
    (_, rows), _ = cv2.phaseCorrelate(polar[0], polar[1])
    degrees = -rows * 360.0 / side  # the content turns against the spectrum's polar rows
    return degrees, degrees + 180.0


def spread_subset(xy: FloatArray, size: tuple[int, int], limit: int,
                  cells: tuple[int, int] = (8, 6)) -> NDArray[np.int64]:
    """Return the rows of at most ``limit`` of the points ``xy``, spread over an image.

    The image (``size``: width, height) is cut into ``cells`` (columns, rows); the points are
    taken one per cell in turn, in their given order within a cell, so a textured corner does
    not take the whole budget and the points' spread (what the pose's accuracy rests on) is
    kept.
    """
    count = len(xy)
    if count <= limit:
        return np.arange(count)
    columns, rows = cells
    column = np.clip((xy[:, 0] * columns / size[0]).astype(np.int64), 0, columns - 1)
    row = np.clip((xy[:, 1] * rows / size[1]).astype(np.int64), 0, rows - 1)
    cell = row * columns + column
    order = np.argsort(cell, kind='stable')
    _, start, per_cell = np.unique(cell[order], return_index=True, return_counts=True)
    rank = np.empty(count, np.int64)
    rank[order] = np.arange(count) - np.repeat(start, per_cell)
    chosen = np.lexsort((np.arange(count), rank))[:limit]
    return np.sort(chosen)

