"""Integrity: checks a localized pose must pass before it is reported, each failure a reason.

A homography can pass every gate of `homography` and still give a pose far off: from a patch
of matches that covers a sliver of the view, the perspective part of the homography (the tilt,
and with it the position) is barely constrained, yet the matches fit it to a fraction of a
pixel. The checks below are about what the pixels can vouch for, not about the truth:

``covariance``
    The pose's covariance (`pose_refinement.pose_covariance`) is finite and positive definite.
``support``
    Enough of the matches back the pose: at least ``min_inliers`` inliers (with fewer, the
    residuals that scale the covariance have under 2·20 − 6 = 34 degrees of freedom, and the
    covariance's own relative error, √(2/ν), passes 24 %: a protection level built on it would
    not be one), and at least ``min_inlier_share`` of the ratio-test matches (a placement that
    most matches disagree with is a minority's: over a repeated texture the matches scatter over
    the copies, 12 % of them on the winning one).
``spread``
    The inliers are not crowded into one patch of what the frame sees of the map: the area of
    their convex hull over the area of the map's outline in the frame (clipped to the frame) is
    at least ``min_spread``. Where the map fills a sliver of the frame (flying high over a map
    taken low) a correct fix needs inliers over most of that sliver. Nor into a narrow cone of
    view: the hull, as the side of a square of the same solid angle (`inlier_view_deg`),
    spans at least ``min_view_deg``. Seen through a narrow cone a plane looks almost the same
    from a camera tilted by θ and moved sideways by height · tan θ, and the covariance, which
    takes the points' errors as independent, does not know how little that is pinned down
    when hundreds of keypoints crowd into a patch (their patches overlap, and so do their
    errors): on z_sweep 2.3 m up, the map a quarter of the frame wide, an ORB fix from 280
    inliers spanning 10.5° was 4.4° off in tilt and 7.5 % of the height off sideways, its
    covariance 3.6 σ short of that (the true pose fitted the matches as well, 0.511 against
    0.505 px RMS); fixes spanning 11.9–12.7° were 2–3 % off, with a NEES of 10 where 3 is
    expected, and from 13° on they were within their covariance. SIFT's narrowest on that
    flight spanned 12.5°, right to 1.1 %.
``blur``
    The frame is not smeared along one direction more than the map's view of the same ground:
    the anisotropy of the image's structure tensor (the ratio of its eigenvalues, the gradient
    energy across and along the dominant direction; Bigün & Granlund 1987) over the part of the
    frame that sees the map, against the same of the map warped into the frame by the
    homography, stays below ``max_blur_ratio``. Motion blur stretches every keypoint along the
    motion, errors the covariance, which takes them as independent, cannot describe; a ground
    with its own grain (crop rows, roads) has it in the map too. Sharp views of the adversarial
    set measure 0.8–1.0, the same smeared over 21 px 3.5–4.0.
``uniqueness``
    No second placement of the frame in the map is nearly as well supported: the robust
    estimator run again on the matches the chosen homography left out (sequential RANSAC, as
    in multi-model fitting: Vincent & Laganière 2001, "Detecting planar homographies in an
    image pair") finds no homography with at least ``rival_share`` of the chosen one's inliers
    (and at least the homography's ``min_inliers``) that puts the frame's centre elsewhere in
    the map, more than ``rival_shift`` of the frame's footprint size away. Over a repeated
    texture (a tiled floor, rows of crops) the copies one period apart get that support; the
    ratio test does not catch them when the copies differ a little, and which copy wins is
    chance.
``uncertainty``
    A protection level in the sense of GNSS integrity monitoring (RTCA DO-229; Ochieng et al.
    2003, "GPS integrity and potential impact on aviation safety"): ``k`` standard deviations
    along the worst direction of the (calibrated) position covariance, ``k ·
    sqrt(λ_max(Σ_xyz))``, must stay within the alert limit, ``alert_limit`` of the camera's
    height — the distance beyond which a fix counts as false. A pose the data do not pin down
    to better than that is not a fix, however well it fits.

`IntegrityConfig(enabled=False)` switches them off (the evaluation measures what they cost).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.footprint import (
    apply_homography,
    clipped_to_half_plane,
    frame_corners,
    polygon_area,
)
from feature_localizer.core.homography import HomographyConfig, quality_failure, robust_fit
from feature_localizer.core.pose_refinement import is_usable_covariance
from feature_localizer.core.rigid_transform import FloatArray

#: The checks, in the order they run, as `IntegrityFailure.check` names them.
CHECKS = ('covariance', 'support', 'spread', 'blur', 'uniqueness', 'uncertainty')


@dataclass(frozen=True)
class IntegrityConfig:
    """Thresholds of the checks (module docstring).

    Attributes
    ----------
    enabled : bool
        Run the checks (else every pose that the pipeline finds is reported).
    min_inliers : int
        Fewest inliers of a fix.
    min_inlier_share : float
        Smallest share of the ratio-test matches that are inliers.
    min_spread : float
        Smallest inlier hull area over the area of the frame that sees the map.
    min_view_deg : float
        Smallest view the inliers' hull spans, degrees (`inlier_view_deg`).
    max_blur_ratio : float
        Largest accepted anisotropy of the frame over the map's (`blur_ratio`). 2.4: the
        adversarial set's true views smeared along a random direction (16 views a length,
        this check off, the others on; 2026-12-25) measured 1.53 in median at 7 px, 1.76 at
        9, 2.40 at 12 (1.98–2.68) and 2.88 at 15 (2.52–3.14); no pose under 2.52 was more
        than 2 % of the height off (at 12 px ORB's at most 1.8 %, 81 % of them inside their
        95 % ellipsoid, SIFT's 1.05 %, all inside), and at 15 px ORB's were up to 3.3 % off,
        44 % inside. It was 2.0 until then, which refused 41 of the 601 frames of a 1280 × 720
        camera's shaking flight (6 ms exposure; ratios 2.0–2.3) that were all correct
        without the check (at most 0.81 % off in frame mode, 0.31 % in flight mode).
    rival_share : float
        Support of a rival placement, as a share of the chosen one's inliers, that makes the
        placement ambiguous.
    rival_shift : float
        Distance of the frame centre's two placements, over the square root of the frame's
        footprint area in the map, beyond which they are different placements.
    protection_sigmas : float
        ``k``: standard deviations of the protection level.
    alert_limit : float
        Largest accepted protection level, as a fraction of the camera's height.

    """

    enabled: bool = True
    min_inliers: int = 20
    min_inlier_share: float = 0.2
    min_spread: float = 0.15
    min_view_deg: float = 12.0
    max_blur_ratio: float = 2.4
    rival_share: float = 0.5
    rival_shift: float = 0.1
    protection_sigmas: float = 2.4
    alert_limit: float = 0.05

    def __post_init__(self) -> None:
        """Refuse thresholds outside their ranges."""
        if self.min_inliers < 4:
            raise ValueError(f'min_inliers must be at least 4, got {self.min_inliers}')
        if not 0.0 <= self.min_inlier_share <= 1.0:
            raise ValueError(f'min_inlier_share must be in [0, 1], got '
                             f'{self.min_inlier_share:g}')
        if not 0.0 <= self.min_spread <= 1.0:
            raise ValueError(f'min_spread must be in [0, 1], got {self.min_spread:g}')
        if not 0.0 <= self.min_view_deg < 180.0:
            raise ValueError(f'min_view_deg must be in [0, 180), got {self.min_view_deg:g}')
        if not self.max_blur_ratio >= 1.0:
            raise ValueError(f'max_blur_ratio must be at least 1, got {self.max_blur_ratio:g}')
        if not 0.0 < self.rival_share <= 1.0:
            raise ValueError(f'rival_share must be in (0, 1], got {self.rival_share:g}')
        if not self.rival_shift > 0.0:
            raise ValueError(f'rival_shift must be positive, got {self.rival_shift:g}')
        if not self.protection_sigmas > 0.0:
            raise ValueError(f'protection_sigmas must be positive, got '
                             f'{self.protection_sigmas:g}')
        if not self.alert_limit > 0.0:
            raise ValueError(f'alert_limit must be positive, got {self.alert_limit:g}')


@dataclass(frozen=True)
class IntegrityFailure:
    """The check that rejected a pose, and why."""

    check: str
    reason: str


def inlier_spread(frame_inliers_xy: FloatArray, H: FloatArray,
                  frame_size: tuple[int, int], map_size: tuple[int, int]) -> float:
    """Hull area of the inliers over the area of the frame that sees the map (0 to 1).

    ``H`` maps frame pixels to map pixels; the map's outline goes into the frame through
    ``H⁻¹`` and is clipped to the frame. 0 when fewer than three inliers or no overlap.
    """
    area = map_area_in_frame(H, frame_size, map_size)
    if len(frame_inliers_xy) < 3 or area <= 0.0:
        return 0.0
    return min(1.0, _hull_area(frame_inliers_xy) / float(area))


def inlier_view_deg(frame_inliers_xy: FloatArray, K: FloatArray) -> float:
    """How wide a view the inliers span: their hull as the side of a square, degrees.

    The hull's area in undistorted frame pixels over f_x f_y is its solid angle (near the
    optical axis); the side is that angle's square root. 0 with fewer than three inliers.
    """
    if len(frame_inliers_xy) < 3:
        return 0.0
    K = np.asarray(K, np.float64)
    return float(np.degrees(np.sqrt(_hull_area(frame_inliers_xy) / (K[0, 0] * K[1, 1]))))


def _hull_area(xy: FloatArray) -> float:
    """Area of the convex hull of points ``xy`` (shape (N, 2), N ≥ 3), pixels²."""
    return float(cv2.contourArea(cv2.convexHull(np.asarray(xy, np.float32))))


def map_area_in_frame(H: FloatArray, frame_size: tuple[int, int],
                      map_size: tuple[int, int]) -> float:
    """Area (frame pixels²) of the part of the frame that sees the map, ``H`` frame → map.

    The map's outline goes into the frame through ``H⁻¹`` and is clipped to the frame; where
    part of the map lies behind the frame camera the outline is unbounded: the whole frame.
    """
    frame = frame_corners(*frame_size).astype(np.float32)
    corners = np.column_stack([frame_corners(*map_size), np.ones(4)]) @ np.linalg.inv(H).T
    if np.all(corners[:, 2] > 0):
        outline = (corners[:, :2] / corners[:, 2:]).astype(np.float32)
        area, _ = cv2.intersectConvexConvex(cv2.convexHull(outline), frame)
        return max(0.0, float(area))
    return float(cv2.contourArea(frame))


@dataclass(frozen=True)
class Rival:
    """The best-supported other placement of a frame (`rival_placement`)."""

    inliers: int
    #: Distance of its frame-centre placement from the chosen one's, over the square root of
    #: the chosen footprint's area in the map.
    shift: float


def rival_placement(frame_xy: FloatArray, map_xy: FloatArray, inlier_mask: NDArray[np.bool_],
                    H: FloatArray, frame_size: tuple[int, int], map_size: tuple[int, int],
                    config: HomographyConfig) -> Rival | None:
    """Return the placement the matches outside ``inlier_mask`` support best, or None.

    A fit that would not pass as a placement itself (`homography.quality_failure`: e.g. many
    frame features matched to one map feature, which collapses the frame to a point) is none.
    """
    outliers = ~inlier_mask
    if outliers.sum() < config.min_inliers:
        return None
    rival, mask = robust_fit(frame_xy[outliers], map_xy[outliers], config)
    if rival is None or quality_failure(rival, int(mask.sum()), frame_size, map_size,
                                        config) is not None:
        return None
    corners = frame_corners(*frame_size)
    centre = np.array([[(frame_size[0] - 1) / 2, (frame_size[1] - 1) / 2]])
    size = np.sqrt(abs(polygon_area(apply_homography(H, corners))))
    shift = float(np.linalg.norm(apply_homography(rival, centre) - apply_homography(H, centre)))
    return Rival(int(mask.sum()), shift / size if size > 0 else np.inf)


def anisotropy(image: NDArray[np.uint8], mask: NDArray[np.uint8] | None = None) -> float:
    """Eigenvalue ratio (≥ 1) of the structure tensor of ``image`` summed over ``mask``.

    ``mask``: the pixels counted are its non-zero ones; without it, every pixel. The 3 × 3
    Sobel gradients of 8-bit pixels are integers (16 bits hold them), and OpenCV sums their
    squares in double precision (``cv2.norm``, which takes the mask itself): exact, and no
    pixel is copied out. The cross term comes from the square of their sum,
    Σ gx·gy = (Σ (gx + gy)² − Σ gx² − Σ gy²) / 2. On survey_30hz's blur checks 0.10–0.12 ms
    a call against 0.27 for float32 gradients multiplied out in numpy, whose float32 sums
    were off in the fifth digit.
    """
    gx = cv2.Sobel(image, cv2.CV_16S, 1, 0, ksize=3)
    gy = cv2.Sobel(image, cv2.CV_16S, 0, 1, ksize=3)
    xx = cv2.norm(gx, cv2.NORM_L2SQR, mask=mask)
    yy = cv2.norm(gy, cv2.NORM_L2SQR, mask=mask)
    xy = (cv2.norm(cv2.add(gx, gy), cv2.NORM_L2SQR, mask=mask) - xx - yy) / 2
    low, high = np.linalg.eigvalsh(np.array([[xx, xy], [xy, yy]], np.float64))
    return float(high / low) if low > 0 else np.inf


def halved(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """``image`` at half resolution (`cv2.pyrDown`), as `blur_ratio` takes the map.

    A half-resolution pixel ``(x, y)`` is centred on the full-resolution pixel ``(2x, 2y)``.
    """
    return np.asarray(cv2.pyrDown(image), np.uint8)


#: Half-resolution pixels → full-resolution pixels, and back (`halved`).
FULL_FROM_HALF = np.diag([2.0, 2.0, 1.0])
HALF_FROM_FULL = np.diag([0.5, 0.5, 1.0])


def blur_ratio(frame: NDArray[np.uint8], map_half: NDArray[np.uint8], H: FloatArray) -> float:
    """`anisotropy` of the frame over that of the map's view of the same ground.

    Both at half the frame's resolution (a smear of a few pixels is not what this check is
    for, and it costs a quarter): the frame `halved`, and the map, `halved` once for every
    frame (``map_half``), warped into it by ``H`` (frame → map pixels, at full resolution);
    over the pixels that see the map, eroded by the gradient's reach; 1 when fewer than 100
    such pixels. Halving the map before the warp rather than after it is the same up to the
    order of a blur and a warp near one pixel for one, and costs a quarter of the warp.
    """
    frame_half = halved(frame)
    height, width = frame_half.shape[:2]
    H_half = HALF_FROM_FULL @ np.asarray(H, np.float64) @ FULL_FROM_HALF
    warped = cv2.warpPerspective(map_half, H_half, (width, height),
                                 flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    polygon = _seen_polygon(H_half, map_half.shape[1], map_half.shape[0], width, height)
    mask = None  # the map fills the frame (the usual case): every pixel
    if not np.array_equal(polygon, frame_corners(width, height)):
        seen = _filled(polygon, width, height)
        # 7 × 7: the gradient's reach (5 × 5) and pyrDown's kernel at half resolution (3 × 3)
        mask = np.asarray(cv2.erode(seen, np.ones((7, 7), np.uint8)), np.uint8)
        if cv2.countNonZero(mask) < 100:
            return 1.0
    return anisotropy(frame_half, mask) / anisotropy(np.asarray(warped, np.uint8), mask)


def _seen_polygon(H: FloatArray, map_width: int, map_height: int, width: int,
                  height: int) -> FloatArray:
    """Return the part of an image's pixel centres that sees the map through ``H``.

    A pixel sees the map when ``H`` (its pixels → map pixels) puts its centre in front of the
    camera (w > 0) and within the map's pixels: five half-planes of the image's pixels,
    since each bound on ``H``'s output times w is linear in them. Their intersection with
    the image is a convex polygon (`footprint.clipped_to_half_plane`); the outline of the
    image's pixel centres (`footprint.frame_corners`, equal) when the map fills it. Fewer
    than three vertices when no pixel sees the map.
    """
    x_row, y_row, w_row = np.asarray(H, np.float64)
    half_planes = np.array([w_row, x_row + 0.5 * w_row, (map_width - 0.5) * w_row - x_row,
                            y_row + 0.5 * w_row, (map_height - 0.5) * w_row - y_row])
    polygon = frame_corners(width, height)
    if np.all(polygon @ half_planes[:, :2].T + half_planes[:, 2] >= 0):
        return polygon  # every corner on every kept side: one product, not five clippings
    for plane in half_planes:
        polygon = clipped_to_half_plane(polygon, plane)
    return polygon


def _filled(polygon: FloatArray, width: int, height: int) -> NDArray[np.uint8]:
    """255 inside the convex ``polygon`` (pixel centres), 0 elsewhere, ``width`` × ``height``."""
    seen = np.zeros((height, width), np.uint8)
    if len(polygon) >= 3:
        shift = 8  # sub-pixel vertices
        cv2.fillConvexPoly(seen, np.round(polygon * (1 << shift)).astype(np.int32), 255,
                           cv2.LINE_8, shift)
    return seen


def protection_level(position_covariance: FloatArray, sigmas: float) -> float:
    """``sigmas`` standard deviations along the worst direction of a 3×3 covariance (m)."""
    largest = float(np.linalg.eigvalsh(np.asarray(position_covariance, np.float64))[-1])
    return sigmas * float(np.sqrt(max(largest, 0.0)))


@dataclass(frozen=True)
class PoseEvidence:
    """What the checks look at, for one pose."""

    #: The pose's height above the ground plane (its world z), m.
    height_m: float
    #: Its calibrated 6×6 covariance (`pose_refinement`), or None.
    covariance: FloatArray | None
    #: `inlier_spread` of its inliers.
    spread: float
    #: Inliers of its homography.
    inliers: int
    #: Ratio-test matches the homography was fitted to.
    matches: int
    #: `rival_placement`, or None.
    rival: Rival | None
    #: `blur_ratio` of the frame and the map.
    blur: float = 1.0
    #: `inlier_view_deg` of its inliers (infinite: not measured).
    view_deg: float = math.inf


def check_pose(evidence: PoseEvidence, config: IntegrityConfig,
               min_inliers: int) -> IntegrityFailure | None:
    """Run the checks; the first that fails, or None if the pose passes (or checks are off).

    ``min_inliers`` is the homography's (`HomographyConfig.min_inliers`): a rival needs as
    many to count.
    """
    if not config.enabled:
        return None
    covariance = evidence.covariance
    if covariance is None or not is_usable_covariance(covariance):
        return IntegrityFailure('covariance', 'the pose covariance is not finite and positive '
                                              'definite (degenerate geometry)')
    inliers, matches = evidence.inliers, evidence.matches
    if inliers < config.min_inliers or inliers < config.min_inlier_share * matches:
        return IntegrityFailure('support', f'{inliers} inliers of {matches} matches (a fix '
                                           f'needs {config.min_inliers} and '
                                           f'{100 * config.min_inlier_share:.0f} %)')
    spread = evidence.spread
    if spread < config.min_spread:
        return IntegrityFailure('spread', f'inliers crowded into {100 * spread:.0f} % of the '
                                          f'view of the map (< {100 * config.min_spread:.0f} %)')
    if evidence.view_deg < config.min_view_deg:
        return IntegrityFailure('spread', f'inliers span {evidence.view_deg:.1f}° of view '
                                          f'(< {config.min_view_deg:g}°): the tilt is not '
                                          'pinned down apart from a sideways shift')
    if evidence.blur > config.max_blur_ratio:
        return IntegrityFailure('blur', f'the frame is {evidence.blur:.1f}× as directional as '
                                        "the map's view of the same ground (motion blur?)")
    rival = evidence.rival
    if (rival is not None and rival.shift > config.rival_shift
            and rival.inliers >= max(min_inliers, config.rival_share * evidence.inliers)):
        return IntegrityFailure('uniqueness', f'another placement {rival.shift:.2f} footprints '
                                              f'away has {rival.inliers} inliers against '
                                              f'{evidence.inliers} (repeated texture?)')
    level = protection_level(covariance[:3, :3], config.protection_sigmas)
    limit = config.alert_limit * evidence.height_m
    if not level <= limit:
        return IntegrityFailure('uncertainty', f'protection level {level:.3g} m '
                                               f'({config.protection_sigmas:g} σ) exceeds the '
                                               f'alert limit {limit:.3g} m '
                                               f'({100 * config.alert_limit:g} % of height)')
    return None
