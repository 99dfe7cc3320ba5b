"""Robust homography estimation from matched points, with quality gates.

The homography ``H`` maps (undistorted) frame pixels to map pixels: ``x_map ~ H x_frame``.
Estimation failure is a value: `HomographyEstimate.failure` says why, ``H`` is then None.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from feature_localizer.core.footprint import (
    apply_homography,
    frame_corners,
    is_convex,
    polygon_area,
)
from feature_localizer.core.rigid_transform import FloatArray

#: Robust estimators by name: OpenCV's RANSAC (the thesis), LMedS and the USAC family
#: (MAGSAC++ is Barath et al. 2020).
ESTIMATORS: dict[str, int] = {
    'RANSAC': cv2.RANSAC,
    'LMEDS': cv2.LMEDS,
    'MAGSAC': cv2.USAC_MAGSAC,
    'USAC_DEFAULT': cv2.USAC_DEFAULT,
    'USAC_ACCURATE': cv2.USAC_ACCURATE,
    'USAC_FAST': cv2.USAC_FAST,
    'USAC_PROSAC': cv2.USAC_PROSAC,
}


@dataclass(frozen=True)
class HomographyConfig:
    """Robust estimation settings and quality gates.

    Attributes
    ----------
    method : str
        A key of `ESTIMATORS`.
    reprojection_threshold : float
        Inlier threshold, map pixels.
    confidence : float
        Desired probability of an outlier-free sample.
    max_iterations : int
        Iteration cap.
    min_inliers : int
        Fewer inliers than this is a failure.
    min_area_ratio, max_area_ratio : float
        Accepted range of (area of the frame's projected outline in the map) / (frame area).
    max_condition : float
        Largest accepted condition number of H on coordinates normalised to the image sizes.

    """

    method: str = 'MAGSAC'
    reprojection_threshold: float = 3.0
    confidence: float = 0.999
    max_iterations: int = 5000
    min_inliers: int = 12
    min_area_ratio: float = 1e-3
    max_area_ratio: float = 1e3
    max_condition: float = 1e3

    def __post_init__(self) -> None:
        """Refuse settings outside their ranges."""
        if self.method not in ESTIMATORS:
            raise ValueError(f"unknown homography method '{self.method}'; known: "
                             f"{', '.join(ESTIMATORS)}")
        if self.reprojection_threshold <= 0:
            raise ValueError('reprojection_threshold must be positive')
        if not 0.0 < self.confidence < 1.0:
            raise ValueError('confidence must be in (0, 1)')
        if self.max_iterations < 1 or self.min_inliers < 4:
            raise ValueError('max_iterations must be ≥ 1 and min_inliers ≥ 4')


@dataclass(frozen=True)
class HomographyEstimate:
    """Result of `estimate_homography`.

    Attributes
    ----------
    H : ndarray, shape (3, 3), float64, or None
        Frame pixels -> map pixels, normalised to ``H[2, 2] == 1``; None on failure.
    inlier_mask : ndarray, shape (M,), bool
        Which of the M matches support H (all False on failure before estimation).
    failure : str or None
        Why there is no (acceptable) homography.

    """

    H: FloatArray | None
    inlier_mask: NDArray[np.bool_]
    failure: str | None = None

    @property
    def inliers(self) -> int:
        """Return the number of inlier matches."""
        return int(self.inlier_mask.sum())


def estimate_homography(
    frame_xy: ArrayLike, map_xy: ArrayLike, frame_size: tuple[int, int],
    map_size: tuple[int, int], config: HomographyConfig | None = None,
) -> HomographyEstimate:
    """Estimate the frame -> map homography from matched points and check that it is plausible.

    Parameters
    ----------
    frame_xy, map_xy : array_like, shape (M, 2)
        Matched pixel positions in the frame and in the map.
    frame_size, map_size : (width, height)
        Image sizes, for the quality gates.
    config : HomographyConfig, optional

    Returns
    -------
    HomographyEstimate

    """
    config = config or HomographyConfig()
    src = np.asarray(frame_xy, dtype=np.float64).reshape(-1, 2)
    dst = np.asarray(map_xy, dtype=np.float64).reshape(-1, 2)
    none = np.zeros(len(src), dtype=bool)
    if len(src) < config.min_inliers:
        return HomographyEstimate(None, none, f'too few matches ({len(src)} < '
                                              f'{config.min_inliers})')
    H, inlier_mask = robust_fit(src, dst, config)
    if H is None:
        return HomographyEstimate(None, none, 'no homography found')
    failure = quality_failure(H, int(inlier_mask.sum()), frame_size, map_size, config)
    if failure:
        return HomographyEstimate(None, inlier_mask, failure)
    return HomographyEstimate(H / H[2, 2], inlier_mask)


def robust_fit(frame_xy: FloatArray, map_xy: FloatArray, config: HomographyConfig
               ) -> tuple[FloatArray | None, NDArray[np.bool_]]:
    """Return the robust estimator's homography and inlier mask, before any quality gate.

    None and no inliers when it finds no model (fewer than four points, all degenerate).
    """
    none = np.zeros(len(frame_xy), dtype=bool)
    if len(frame_xy) < 4:
        return None, none
    found, mask = cv2.findHomography(frame_xy, map_xy, ESTIMATORS[config.method],
                                     config.reprojection_threshold,
                                     maxIters=config.max_iterations,
                                     confidence=config.confidence)
    # OpenCV returns None (not typed so) when no model was found
    if found is None or mask is None or np.size(found) != 9:
        return None, none
    return np.asarray(found, dtype=np.float64), np.asarray(mask).reshape(-1).astype(bool)


def quality_failure(H: FloatArray, inliers: int, frame_size: tuple[int, int],
                    map_size: tuple[int, int], config: HomographyConfig) -> str | None:
    """Why ``H`` (frame → map, ``inliers`` supporting it) is no placement; None if it is one.

    Too few inliers, degenerate, the frame's outline crossing the horizon or not convex, an
    area ratio or a conditioning outside ``config``'s bounds.
    """
    if inliers < config.min_inliers:
        return f'too few inliers ({inliers} < {config.min_inliers})'
    if not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
        return 'degenerate homography (non-finite or H[2,2] = 0)'
    corners = frame_corners(*frame_size)
    homogeneous_w = (corners @ H[2, :2] + H[2, 2]) / H[2, 2]
    if np.any(homogeneous_w <= 0):
        return 'frame outline crosses the horizon of the map camera'
    outline = apply_homography(H, corners)
    if not is_convex(outline):
        return 'projected frame outline is not convex'
    area_ratio = abs(polygon_area(outline)) / float(frame_size[0] * frame_size[1])
    if not config.min_area_ratio <= area_ratio <= config.max_area_ratio:
        return (f'projected area ratio {area_ratio:.3g} outside '
                f'[{config.min_area_ratio:g}, {config.max_area_ratio:g}]')
    condition = _normalised_condition(H, frame_size, map_size)
    if condition > config.max_condition:
        return f'ill-conditioned homography (condition {condition:.3g})'
    return None


def _normalised_condition(H: FloatArray, frame_size: tuple[int, int],
                          map_size: tuple[int, int]) -> float:
    """Condition number of ``H`` between coordinates centred on each image, its longer side 2.

    Its singular values' ratio, which no scale of ``H`` changes (so none is taken out); inf if
    the smallest is 0.
    """
    def to_unit(size: tuple[int, int]) -> FloatArray:
        s = 2.0 / max(size)
        return np.array([[s, 0, -s * size[0] / 2], [0, s, -s * size[1] / 2], [0, 0, 1]])

    def from_unit(size: tuple[int, int]) -> FloatArray:  # to_unit's inverse
        s = max(size) / 2.0
        return np.array([[s, 0, size[0] / 2], [0, s, size[1] / 2], [0, 0, 1]])

    singular = np.linalg.svd(to_unit(map_size) @ H @ from_unit(frame_size), compute_uv=False)
    return float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf
