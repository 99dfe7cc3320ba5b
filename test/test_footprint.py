"""Plane geometry of footprints: convexity and area of polygons, with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from feature_localizer.core.footprint import is_convex, polygon_area


def _star(points: int, step: int) -> np.ndarray:
    """A regular ``points``-gon's vertices, visited ``step`` at a time ({5/2}: a pentagram)."""
    angles = 2 * math.pi * step * np.arange(points) / points
    return np.column_stack([np.cos(angles), np.sin(angles)])


def test_convex_polygons_either_way_round_are_convex_and_nothing_else_is():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    assert is_convex(square) and is_convex(square[::-1])
    assert is_convex(_star(7, 1)) and is_convex(_star(7, 1)[::-1])
    assert not is_convex(_star(5, 2))  # every turn the same way, but it winds twice
    assert not is_convex(_star(7, 3))
    assert not is_convex(square[[0, 2, 1, 3]])  # a bow tie: it crosses itself
    dent = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [2.0, 1.0], [0.0, 1.0]])
    assert not is_convex(dent)
    assert not is_convex(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 1.0]]))  # straight
    assert not is_convex(square[:2])
    assert not is_convex(np.array([[0.0, 0.0], [1.0, 0.0], [np.nan, 1.0]]))


def test_polygon_area_is_signed_by_the_way_round():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    assert polygon_area(square) == 2.0 and polygon_area(square[::-1]) == -2.0
    circle_ish = _star(100, 1)  # 100 triangles of two unit sides at 3.6°
    assert abs(polygon_area(circle_ish)) == pytest.approx(50 * math.sin(2 * math.pi / 100))
