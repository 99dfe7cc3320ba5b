"""Pictures of what the pipeline did: keypoints, matches side by side, projected outlines."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from feature_localizer.core.features import Features
from feature_localizer.core.image_array import ImageArray

GREEN, RED, YELLOW, WHITE = (60, 200, 60), (40, 40, 230), (0, 215, 255), (255, 255, 255)
#: Colour of the projected footprint points (BGR magenta: no texture or match line has it).
FOOTPRINT = (255, 0, 255)
#: At most this many match lines are drawn (a random, fixed subset beyond that).
MAX_LINES = 400
_cv: Any = cv2


def to_bgr(image: ImageArray) -> NDArray[np.uint8]:
    """Return a BGR uint8 copy of a grayscale or BGR image."""
    if image.ndim == 2:
        return np.asarray(cv2.cvtColor(np.asarray(image, np.uint8), cv2.COLOR_GRAY2BGR))
    return np.array(image[:, :, :3], dtype=np.uint8)


def draw_keypoints(image: ImageArray, features: Features) -> NDArray[np.uint8]:
    """Return the image with each keypoint drawn at its size and orientation."""
    out = to_bgr(image)
    _cv.drawKeypoints(out, list(features.keypoints), out, YELLOW,
                      cv2.DRAW_MATCHES_FLAGS_DRAW_RICH_KEYPOINTS)
    return out


def side_by_side(left: ImageArray, right: ImageArray) -> tuple[NDArray[np.uint8], int]:
    """Put both images on one canvas; return it and the x offset of the right one."""
    a, b = to_bgr(left), to_bgr(right)
    height = max(a.shape[0], b.shape[0])
    canvas = np.zeros((height, a.shape[1] + b.shape[1], 3), np.uint8)
    canvas[:a.shape[0], :a.shape[1]] = a
    canvas[:b.shape[0], a.shape[1]:] = b
    return canvas, a.shape[1]


def draw_matches(left: ImageArray, right: ImageArray, left_xy: ArrayLike, right_xy: ArrayLike,
                 inlier_mask: ArrayLike | None = None,
                 right_polygon_xy: ArrayLike | None = None) -> NDArray[np.uint8]:
    """Draw matches as lines between the images, inliers green, the others red.

    Parameters
    ----------
    left, right : ndarray
        The two images (grayscale or BGR).
    left_xy, right_xy : array_like, shape (M, 2)
        Matched pixel positions.
    inlier_mask : array_like, shape (M,), bool, optional
    right_polygon_xy : array_like, shape (K, 2), optional
        A polygon to draw in the right image (the left image's projected outline or the
        footprint points).

    """
    canvas, offset = side_by_side(left, right)
    a = np.asarray(left_xy, np.float64).reshape(-1, 2)
    b = np.asarray(right_xy, np.float64).reshape(-1, 2) + [offset, 0]
    mask = (np.ones(len(a), bool) if inlier_mask is None
            else np.asarray(inlier_mask, bool).reshape(-1))
    for is_inlier in (False, True):  # inliers on top
        for p, q in zip(a[mask == is_inlier], b[mask == is_inlier], strict=True):
            cv2.line(canvas, _pixel(p), _pixel(q), GREEN if is_inlier else RED, 1, cv2.LINE_AA)
    if right_polygon_xy is not None:
        polygon = np.asarray(right_polygon_xy, np.float64).reshape(-1, 2) + [offset, 0]
        if np.all(np.isfinite(polygon)):
            cv2.polylines(canvas, [np.round(polygon).astype(np.int32)], True, YELLOW, 2,
                          cv2.LINE_AA)
    return canvas


def draw_points(canvas: NDArray[np.uint8], points_xy: ArrayLike, offset_x: int = 0,
                colour: tuple[int, int, int] = WHITE) -> None:
    """Draw points (shape (N, 2)) as filled circles, in place; NaN points are skipped."""
    for p in np.asarray(points_xy, np.float64).reshape(-1, 2):
        if np.all(np.isfinite(p)):
            cv2.circle(canvas, _pixel(p + [offset_x, 0]), 5, colour, -1, cv2.LINE_AA)


def draw_text(canvas: NDArray[np.uint8], lines: list[str]) -> None:
    """Write lines of text in the top left corner, in place, on a dark box to stay legible."""
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.6
    for i, line in enumerate(lines):
        (width, height), baseline = cv2.getTextSize(line, font, scale, 1)
        top = 6 + 24 * i
        cv2.rectangle(canvas, (4, top), (16 + width, top + height + baseline + 6), (0, 0, 0),
                      -1)
        cv2.putText(canvas, line, (10, top + height + 3), font, scale, WHITE, 1, cv2.LINE_AA)


def _pixel(p: NDArray[np.float64]) -> tuple[int, int]:
    return int(round(float(p[0]))), int(round(float(p[1])))


def annotate_localization(frame: ImageArray, map_image: ImageArray, frame_xy: ArrayLike | None,
                          map_xy: ArrayLike | None, inlier_mask: ArrayLike | None,
                          footprint_xy: ArrayLike | None, lines: list[str]) -> NDArray[np.uint8]:
    """Frame (left) and map (right) with match lines, the five footprint points and text.

    The footprint points (centre, then the square) are drawn in `FOOTPRINT` colour in the map,
    joined by the square's outline; at most `MAX_LINES` match lines are drawn.
    """
    if frame_xy is None or map_xy is None:
        canvas, offset = side_by_side(frame, map_image)
    else:
        a = np.asarray(frame_xy, np.float64).reshape(-1, 2)
        b = np.asarray(map_xy, np.float64).reshape(-1, 2)
        mask = (np.ones(len(a), bool) if inlier_mask is None
                else np.asarray(inlier_mask, bool).reshape(-1))
        if len(a) > MAX_LINES:
            keep = np.random.default_rng(0).choice(len(a), MAX_LINES, replace=False)
            a, b, mask = a[keep], b[keep], mask[keep]
        canvas = draw_matches(frame, map_image, a, b, mask)
        offset = to_bgr(frame).shape[1]
    if footprint_xy is not None:
        points = np.asarray(footprint_xy, np.float64).reshape(-1, 2)
        if np.all(np.isfinite(points)):
            square = np.round(points[1:] + [offset, 0]).astype(np.int32)
            cv2.polylines(canvas, [square], True, FOOTPRINT, 2, cv2.LINE_AA)
            draw_points(canvas, points, offset, FOOTPRINT)
    draw_text(canvas, lines)
    return canvas
