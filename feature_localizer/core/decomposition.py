"""Homography decomposition into camera motion and plane, and the choice among the solutions.

For a plane ``n^T X_map = d`` (normal ``n`` in the map camera frame, pointing from the camera to
the plane, distance ``d > 0``) seen by the map camera and the MAV (frame) camera with
``X_frame = R X_map + T``, normalised image points are related by
``x_frame ~ (R + (T / d) n^T) x_map`` (Malis & Vargas 2007, "Deeper understanding of the
homography decomposition for vision-based control"). The pixel homography H maps frame pixels
to map pixels, so the normalised one decomposed here is ``G = K_frame^-1 H^-1 K_map``; the map
camera's distance ``d`` to the plane is known from its pose, so ``T = (T/d) d`` is metric.

Decomposition gives up to four solutions. Those that put the matched points behind either camera
are impossible; of the rest the one whose normal agrees with the normal expected from the map
camera's pose is chosen, and the thesis's heuristics (least change from the last pose, else the
smallest tilt between the cameras) decide what the normal leaves open.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np
from numpy.typing import ArrayLike

from feature_localizer.core.rigid_transform import FloatArray, RigidTransform

#: Decision rules, as reported in `DecompositionChoice.rule`.
RULES = ('only_visible', 'normal_prior', 'last_pose', 'small_tilt')


@dataclass(frozen=True)
class PlaneMotion:
    """One decomposition solution.

    Attributes
    ----------
    R : ndarray, shape (3, 3)
        ``R_frame_map``: rotation from the map camera frame to the frame camera frame.
    t_over_d : ndarray, shape (3,)
        ``T / d``: translation of ``X_frame = R X_map + T`` over the map camera's plane distance.
    normal : ndarray, shape (3,)
        Unit plane normal in the map camera frame, pointing from the camera to the plane.

    """

    R: FloatArray
    t_over_d: FloatArray
    normal: FloatArray

    def T_map_frame(self, plane_distance: float) -> RigidTransform:
        """Pose of the frame camera in the map camera frame, metric for the given distance."""
        return RigidTransform(self.R, self.t_over_d * plane_distance).inverse()


@dataclass(frozen=True)
class DecompositionChoice:
    """All solutions, which were physically possible, and the chosen one with its rule."""

    candidates: tuple[PlaneMotion, ...]
    visible: tuple[int, ...]
    chosen: int | None
    rule: str | None
    failure: str | None = None

    @property
    def motion(self) -> PlaneMotion | None:
        """Return the chosen solution, or None on failure."""
        return None if self.chosen is None else self.candidates[self.chosen]


def normalised_homography(H: ArrayLike, K_frame: ArrayLike, K_map: ArrayLike) -> FloatArray:
    """``G = K_frame^-1 H^-1 K_map`` for H mapping frame pixels to map pixels, det(G) = 1."""
    G = np.linalg.inv(np.asarray(K_frame, np.float64)) @ np.linalg.inv(
        np.asarray(H, np.float64)) @ np.asarray(K_map, np.float64)
    result: FloatArray = G / np.cbrt(np.linalg.det(G))
    return result


def decompose(G: ArrayLike) -> tuple[PlaneMotion, ...]:
    """All solutions of a normalised homography (map -> frame normalised coordinates)."""
    _, rotations, translations, normals = cv2.decomposeHomographyMat(
        np.asarray(G, np.float64), np.eye(3))
    return tuple(PlaneMotion(np.asarray(R, np.float64), np.asarray(t, np.float64).reshape(3),
                             np.asarray(n, np.float64).reshape(3))
                 for R, t, n in zip(rotations, translations, normals, strict=True))


def visible_fraction(motion: PlaneMotion, map_normalised: FloatArray) -> float:
    """Fraction of map points (normalised, shape (N, 2)) in front of both cameras.

    A point ``m`` of the map image lies on the plane at depth ``d / (n . m)`` in the map camera;
    in the frame camera it is at ``d (R m / (n . m) + T/d)``, whose z must be positive too.
    """
    if len(map_normalised) == 0:
        return 0.0
    m = np.asarray(map_normalised, np.float64).reshape(-1, 2)
    n, third_row = motion.normal, motion.R[2]
    n_dot_m = m @ n[:2] + n[2]
    # z > 0 times n . m > 0: no division (nor the errstate that cost as much as the rest)
    ok = (n_dot_m > 0) & (m @ third_row[:2] + third_row[2] + motion.t_over_d[2] * n_dot_m > 0)
    return float(ok.mean())


def choose(
    candidates: tuple[PlaneMotion, ...], map_normalised: ArrayLike,
    expected_normal: ArrayLike | None = None, previous_R: ArrayLike | None = None,
    normal_tolerance_deg: float = 25.0, ambiguity_margin_deg: float = 1.0,
    min_visible: float = 0.9,
) -> DecompositionChoice:
    """Pick the physically possible solution that fits the prior knowledge.

    Parameters
    ----------
    candidates : tuple of PlaneMotion
        From `decompose`.
    map_normalised : array_like, shape (N, 2)
        Normalised map-camera coordinates of the inlier matches.
    expected_normal : array_like, shape (3,), optional
        Plane normal in the map camera frame known from the map camera's pose.
    previous_R : array_like, shape (3, 3), optional
        ``R_frame_map`` of the previous frame, for the least-change heuristic.
    normal_tolerance_deg : float
        Largest angle between a candidate's normal and the expected one.
    ambiguity_margin_deg : float
        Candidates whose normals are this close to the best one's angle are left to the
        heuristics.
    min_visible : float
        Fraction of points that must lie in front of both cameras.

    Returns
    -------
    DecompositionChoice

    """
    points = np.asarray(map_normalised, np.float64).reshape(-1, 2)
    visible = tuple(i for i, c in enumerate(candidates)
                    if visible_fraction(c, points) >= min_visible)
    if not visible:
        return DecompositionChoice(candidates, visible, None, None,
                                   'no decomposition puts the points in front of both cameras')
    if len(visible) == 1:
        return DecompositionChoice(candidates, visible, visible[0], 'only_visible')
    remaining = list(visible)
    if expected_normal is not None:
        n_expected = np.asarray(expected_normal, np.float64)
        n_expected = n_expected / np.linalg.norm(n_expected)
        angles = {i: _angle_deg(candidates[i].normal, n_expected) for i in remaining}
        remaining = sorted((i for i in remaining if angles[i] <= normal_tolerance_deg),
                           key=angles.__getitem__)
        if not remaining:
            return DecompositionChoice(
                candidates, visible, None, None,
                f'no decomposition agrees with the expected plane normal (closest '
                f'{min(angles.values()):.1f}° > {normal_tolerance_deg:g}°)')
        if len(remaining) == 1 or (angles[remaining[1]] - angles[remaining[0]]
                                   > ambiguity_margin_deg):
            return DecompositionChoice(candidates, visible, remaining[0], 'normal_prior')
        # the normals are too alike to tell the solutions apart: the heuristics decide
        remaining = [i for i in remaining
                     if angles[i] - angles[remaining[0]] <= ambiguity_margin_deg]
    if previous_R is not None:
        R_prev = np.asarray(previous_R, np.float64)
        best = min(remaining, key=lambda i: _rotation_angle_deg(candidates[i].R @ R_prev.T))
        return DecompositionChoice(candidates, visible, best, 'last_pose')
    best = min(remaining, key=lambda i: _angle_deg(candidates[i].R[2], np.array([0, 0, 1.0])))
    return DecompositionChoice(candidates, visible, best, 'small_tilt')


def _angle_deg(a: FloatArray, b: FloatArray) -> float:
    cosine = float(a @ b) / (math.sqrt(float(a @ a)) * math.sqrt(float(b @ b)))
    return math.degrees(math.acos(min(max(cosine, -1.0), 1.0)))


def _rotation_angle_deg(R: FloatArray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))
