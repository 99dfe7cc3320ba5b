"""Where the camera's image lands in the map: projected outline and the thesis's five points."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from feature_localizer.core.rigid_transform import FloatArray, RigidTransform


def plane_to_image(K: FloatArray, T_world_cam: RigidTransform) -> FloatArray:
    """Homography from ground-plane coordinates ``(X, Y, 1)`` (metres, z = 0) to pixels."""
    T_cam_world = T_world_cam.inverse()
    columns = np.column_stack([T_cam_world.R[:, 0], T_cam_world.R[:, 1], T_cam_world.t])
    H: FloatArray = K @ columns
    return H


def frame_corners(width: int, height: int) -> FloatArray:
    """Corners of a ``width`` × ``height`` image, clockwise from the top left, shape (4, 2)."""
    return np.array([[0.0, 0.0], [width - 1.0, 0.0], [width - 1.0, height - 1.0],
                     [0.0, height - 1.0]])


def five_points(width: int, height: int) -> FloatArray:
    """Return the thesis's five footprint points: the image centre, then a square around it.

    The square's half side is a quarter of the shorter image side, so it stays inside the image
    for every aspect ratio.

    Returns
    -------
    ndarray, shape (5, 2)
        Centre first, then the square's corners clockwise from the top left, (x, y) pixels.

    """
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    half = min(width, height) / 4.0
    return np.array([[cx, cy], [cx - half, cy - half], [cx + half, cy - half],
                     [cx + half, cy + half], [cx - half, cy + half]])


def apply_homography(H: ArrayLike, points_xy: ArrayLike) -> FloatArray:
    """Map points (shape (N, 2)) by a 3×3 homography; points sent to infinity become NaN."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    M = np.asarray(H, np.float64)
    homogeneous = pts @ M[:, :2].T + M[:, 2]  # H · (x, y, 1), without stacking the ones
    w = homogeneous[:, 2:3]
    # NaN rather than a near-zero w: dividing by NaN raises no warning (no errstate to enter,
    # which cost as much as the rest: this runs a dozen times a tracked frame)
    out: FloatArray = homogeneous[:, :2] / np.where(np.abs(w) > 1e-12, w, np.nan)
    return out


def polygon_area(points_xy: ArrayLike) -> float:
    """Signed area of a polygon (shoelace formula); positive for clockwise image polygons."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def is_convex(points_xy: ArrayLike) -> bool:
    """Whether a polygon is strictly convex and not self-intersecting (consistent turn signs)."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 3 or not np.all(np.isfinite(pts)):
        return False
    edges = np.roll(pts, -1, axis=0) - pts
    following = np.roll(edges, -1, axis=0)
    turns = edges[:, 0] * following[:, 1] - edges[:, 1] * following[:, 0]
    if not (np.all(turns > 0) or np.all(turns < 0)):
        return False
    # consistent turns can still wind twice (a pentagram); the total turning must be one
    # circle: each exterior angle, in (-π, π), from the cross and dot products of its edges
    total = np.sum(np.arctan2(turns, np.einsum('ij,ij->i', edges, following)))
    return bool(abs(abs(total) - 2 * np.pi) < 1e-6)


def clipped_to_half_plane(polygon: ArrayLike, plane: ArrayLike) -> FloatArray:
    """Return the part of a convex ``polygon`` (N × 2) where ``plane`` · (x, y, 1) ≥ 0.

    One step of Sutherland–Hodgman clipping (Sutherland & Hodgman 1974, "Reentrant polygon
    clipping"): the result stays convex, and is empty (0 × 2) when nothing is on that side.
    """
    points = np.asarray(polygon, np.float64).reshape(-1, 2)
    a, b, c = np.asarray(plane, np.float64)
    value = points @ np.array([a, b]) + c
    if np.all(value >= 0):
        return points.copy()  # wholly on the kept side (the usual case: one test, not a loop)
    kept = []
    for i in range(len(points)):
        j = (i + 1) % len(points)
        if value[i] >= 0:
            kept.append(points[i])
        if (value[i] >= 0) != (value[j] >= 0):
            t = value[i] / (value[i] - value[j])
            kept.append(points[i] + t * (points[j] - points[i]))
    return np.array(kept, np.float64).reshape(-1, 2)


def frustum_segments(K: ArrayLike, width: int, height: int, T_world_cam: RigidTransform,
                     far_m: float = 1.0) -> FloatArray:
    """Line segments drawing a camera's viewing pyramid down to the ground plane.

    Each image corner's ray ends where it meets the plane z = 0, or ``far_m`` metres along it
    if it never does; the segments are the four rays and the outline joining their ends.

    Returns
    -------
    ndarray, shape (8, 2, 3)
        Start and end point of each segment in the world frame.

    """
    corners = np.column_stack([frame_corners(width, height), np.ones(4)])
    directions = (T_world_cam.R @ (np.linalg.inv(np.asarray(K, np.float64)) @ corners.T)).T
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    centre = T_world_cam.t
    ends = []
    for d in directions:
        reach = -centre[2] / d[2] if d[2] < 0 else far_m
        ends.append(centre + d * (reach if reach > 0 else far_m))
    rays = [(centre, end) for end in ends]
    outline = [(ends[i], ends[(i + 1) % 4]) for i in range(4)]
    return np.array(rays + outline)
