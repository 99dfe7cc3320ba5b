"""The map as flight mode sees it: a pyramid of levels, features per level, a spatial index.

A map image of any size is taken to levels ``√2`` apart in ground sampling distance (level
``l`` is the map shrunk by ``LEVEL_STEP ** l``, area-averaged so nothing aliases). Each level's
features are detected tile by tile (tiles overlap by ``TILE_OVERLAP`` pixels so a feature near
a seam is described with all its support, and each keypoint is kept by the one tile whose core
holds it), with a keypoint budget per tile that gives the map the density a frame of
``reference_pixels`` gets from the algorithm's ``max_features``. A grid of cells per level
answers "which features lie in this rectangle" in time proportional to the rectangle, not to
the map: that is what keeps a prior-aided frame's cost flat in the map's size.

Levels are cached on disk (``$FEATURE_LOCALIZER_CACHE``, default
``~/.cache/feature_localizer/map_index``) under a key made of the map's pixels, the
algorithm, its parameters and the pyramid's settings, so a second load of the same map costs a
file read. Pixel conventions: a level pixel ``(x, y)`` is the map pixel ``((x + ½)·f − ½,
(y + ½)·f − ½)`` for the level's factor ``f`` (pixel centres, as OpenCV resizes).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
import hashlib
import json
import math
import os
from pathlib import Path
import tempfile
import time
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.features import create_feature_algorithm, Features, to_gray_uint8
from feature_localizer.core.integrity import halved
from feature_localizer.core.rigid_transform import FloatArray

#: Ground sampling distance ratio of successive levels.
LEVEL_STEP = math.sqrt(2.0)
#: Side of a detection tile, level pixels.
TILE_SIDE = 1024
#: Overlap of neighbouring tiles, pixels (more than the largest descriptor's support).
TILE_OVERLAP = 96
#: Side of a spatial-index cell, level pixels.
CELL_SIDE = 64
#: Keypoint density of the full-resolution level, in units of a frame's: a frame finer than
#: the map is shrunk to the map's GSD and then covers few map pixels, all of whose features
#: it needs.
FINEST_DENSITY = 4.0
#: Format of the cached levels; part of the cache key.
CACHE_VERSION = 2


def level_factor(level: int) -> float:
    """Map pixels per level pixel at ``level``."""
    return float(LEVEL_STEP ** level)


def level_scale_matrix(factor: float) -> FloatArray:
    """Homography from map pixels to the pixels of a level of ``factor`` (pixel centres)."""
    return np.array([[1 / factor, 0, 0.5 / factor - 0.5],
                     [0, 1 / factor, 0.5 / factor - 0.5],
                     [0, 0, 1.0]])


@dataclass(frozen=True)
class MapLevel:
    """One level of the pyramid: its image, features and their spatial index."""

    index: int
    image: NDArray[np.uint8]
    features: Features
    #: Feature rows by cell, cell ``(cx, cy)`` at ``cells[cy * columns + cx]``.
    cells: tuple[NDArray[np.int64], ...]
    columns: int

    @property
    def factor(self) -> float:
        """Map pixels per level pixel."""
        return level_factor(self.index)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the level image."""
        return self.image.shape[1], self.image.shape[0]

    @cached_property
    def half_image(self) -> NDArray[np.uint8]:
        """The level image `integrity.halved`, for the blur check: made when first needed."""
        return halved(self.image)

    @property
    def from_map(self) -> FloatArray:
        """Homography map pixels → level pixels."""
        return level_scale_matrix(self.factor)

    def features_in(self, x0: float, y0: float, x1: float, y1: float) -> NDArray[np.int64]:
        """Rows of the features inside the rectangle ``[x0, x1] × [y0, y1]`` (level pixels)."""
        width, height = self.size
        x0, x1 = max(x0, 0.0), min(x1, width - 1.0)
        y0, y1 = max(y0, 0.0), min(y1, height - 1.0)
        if x1 < x0 or y1 < y0 or not len(self.features):
            return np.zeros(0, np.int64)
        rows = [self.cells[cy * self.columns + cx]
                for cy in range(int(y0 // CELL_SIDE), int(y1 // CELL_SIDE) + 1)
                for cx in range(int(x0 // CELL_SIDE), int(x1 // CELL_SIDE) + 1)]
        candidates = np.concatenate(rows) if rows else np.zeros(0, np.int64)
        xy = self.points_xy[candidates]
        inside = ((xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1))
        return candidates[inside]

    @cached_property
    def points_xy(self) -> FloatArray:
        """Keypoint positions, level pixels (computed once)."""
        return self.features.points_xy

    @cached_property
    def responses(self) -> FloatArray:
        """Keypoint detector responses (computed once)."""
        return np.array([kp.response for kp in self.features.keypoints], np.float64)


@dataclass(frozen=True)
class MapLoadReport:
    """What loading a map index cost."""

    seconds: float
    from_cache: bool
    levels: int
    features: int
    #: Bytes held by the level images and the features.
    bytes: int

    def summary(self) -> str:
        """One line for a log or a terminal."""
        source = 'from the cache' if self.from_cache else 'detected'
        return (f'map index: {self.levels} levels, {self.features} features, '
                f'{self.bytes / 2 ** 20:.0f} MiB, {source} in {self.seconds:.2f} s')


class MapIndex:
    """The map pyramid with features per level, for one feature algorithm.

    Build it with `MapIndex.build`; ``levels[0]`` is the map at full resolution.
    """

    def __init__(self, levels: list[MapLevel], algorithm: str, report: MapLoadReport) -> None:
        self.levels = levels
        self.algorithm = algorithm
        self.report = report

    @classmethod
    def build(cls, image: NDArray[Any], algorithm: str, params: dict[str, Any] | None = None,
              reference_pixels: int = 752 * 480, max_factor: float = 8.0,
              cache_dir: str | os.PathLike[str] | None = None,
              progress: Callable[[int, int], None] | None = None) -> MapIndex:
        """Detect (or read from the cache) the features of every level of ``image``.

        Parameters
        ----------
        image : ndarray
            The map, grayscale or BGR.
        algorithm, params : str, dict
            The feature algorithm and its parameter overrides (`features`).
        reference_pixels : int
            Pixels of the frames the map will meet: tiles get the keypoint density that
            ``max_features`` gives such a frame.
        max_factor : float
            The coarsest level shrinks the map by at most this (and keeps ≥ 64 pixels a side).
        cache_dir : path, optional
            Where levels are cached (default: `default_cache_dir`); ``''`` disables caching.
        progress : callable, optional
            ``progress(done, total)`` over the tiles detected.

        """
        start = time.perf_counter()
        params = dict(params or {})
        gray = to_gray_uint8(image)
        probe = create_feature_algorithm(algorithm, **params)  # validates name and params
        count = _level_count(gray.shape[1], gray.shape[0], max_factor)
        key = _cache_key(gray, probe.name, probe.params, reference_pixels, count)
        directory = default_cache_dir() if cache_dir is None else cache_dir
        cached = _read_cache(Path(directory) / f'{key}.npz', count) if directory else None
        images = [gray] + [shrink(gray, level_factor(level)) for level in range(1, count)]
        if cached is not None:
            features = cached
        else:
            features = _detect_levels(images, probe.name, probe.params, reference_pixels,
                                      progress)
            if directory:
                _write_cache(Path(directory) / f'{key}.npz', features)
        levels = [_indexed(level, images[level], features[level]) for level in range(count)]
        total_bytes = sum(level.image.nbytes + level.features.descriptors.nbytes
                          + 56 * len(level.features) for level in levels)
        report = MapLoadReport(time.perf_counter() - start, cached is not None, count,
                               sum(len(level.features) for level in levels), total_bytes)
        return cls(levels, probe.name, report)

    def level_for(self, scale: float) -> MapLevel:
        """Return the coarsest level no coarser than ``scale`` (frame GSD over map GSD).

        Matching a frame of that GSD against it neither upsamples the frame (the frame is
        only shrunk when it is finer than the map) nor the map.
        """
        chosen = self.levels[0]
        for level in self.levels:
            if level.factor <= scale * (1 + 1e-9):
                chosen = level
        return chosen


def default_cache_dir() -> Path:
    """``$FEATURE_LOCALIZER_CACHE`` or ``~/.cache/feature_localizer/map_index``."""
    configured = os.environ.get('FEATURE_LOCALIZER_CACHE')
    if configured:
        return Path(configured)
    return Path.home() / '.cache' / 'feature_localizer' / 'map_index'


def _level_count(width: int, height: int, max_factor: float) -> int:
    count = 1
    while (level_factor(count) <= max_factor * (1 + 1e-9)
           and min(width, height) / level_factor(count) >= 64):
        count += 1
    return count


def shrink(gray: NDArray[np.uint8], factor: float) -> NDArray[np.uint8]:
    """Shrink an image ``factor`` times by area averaging (no aliasing)."""
    size = (max(1, round(gray.shape[1] / factor)), max(1, round(gray.shape[0] / factor)))
    return np.asarray(cv2.resize(gray, size, interpolation=cv2.INTER_AREA), np.uint8)


def _tile_budget(algorithm_params: dict[str, Any], reference_pixels: int, density: float) -> int:
    budget = int(algorithm_params.get('max_features', 0) or 0)
    if not budget:
        return 0
    return max(1, round(density * budget * TILE_SIDE * TILE_SIDE / reference_pixels))


def _detect_levels(images: list[NDArray[np.uint8]], name: str, params: dict[str, Any],
                   reference_pixels: int,
                   progress: Callable[[int, int], None] | None) -> list[Features]:
    algorithms = []
    for level in range(len(images)):
        tile_params = dict(params)
        if 'max_features' in params:
            density = FINEST_DENSITY if level == 0 else 1.0
            tile_params['max_features'] = min(100000, _tile_budget(params, reference_pixels,
                                                                   density))
        algorithms.append(create_feature_algorithm(name, **tile_params))
    tiles = [(level, x0, y0) for level, image in enumerate(images)
             for y0 in range(0, image.shape[0], TILE_SIDE)
             for x0 in range(0, image.shape[1], TILE_SIDE)]
    found: list[list[tuple[Any, NDArray[Any]]]] = [[] for _ in images]
    for done, (level, x0, y0) in enumerate(tiles, 1):
        found[level].append(_detect_tile(algorithms[level], images[level], x0, y0))
        if progress is not None:
            progress(done, len(tiles))
    return [_joined(parts, algorithms[0].binary) for parts in found]


def _detect_tile(algorithm: Any, image: NDArray[np.uint8], x0: int,
                 y0: int) -> tuple[list[Any], NDArray[Any]]:
    """Features of the tile at ``(x0, y0)`` whose keypoints lie in its core, in level pixels."""
    height, width = image.shape
    left, top = max(0, x0 - TILE_OVERLAP), max(0, y0 - TILE_OVERLAP)
    right = min(width, x0 + TILE_SIDE + TILE_OVERLAP)
    bottom = min(height, y0 + TILE_SIDE + TILE_OVERLAP)
    features = algorithm.detect_and_compute(image[top:bottom, left:right])
    kept, rows = [], []
    for row, keypoint in enumerate(features.keypoints):
        x, y = keypoint.pt[0] + left, keypoint.pt[1] + top
        if x0 - 0.5 <= x < x0 + TILE_SIDE - 0.5 and y0 - 0.5 <= y < y0 + TILE_SIDE - 0.5:
            kept.append(cv2.KeyPoint(x, y, keypoint.size, keypoint.angle, keypoint.response,
                                     keypoint.octave, keypoint.class_id))
            rows.append(row)
    return kept, features.descriptors[np.asarray(rows, np.int64)]


def _joined(parts: list[tuple[list[Any], NDArray[Any]]], binary: bool) -> Features:
    keypoints = [kp for part, _ in parts for kp in part]
    if not keypoints:
        empty = np.zeros((0, 32), np.uint8) if binary else np.zeros((0, 128), np.float32)
        return Features((), empty)
    return Features(tuple(keypoints), np.concatenate([d for kps, d in parts if len(kps)]))


def _indexed(level: int, image: NDArray[np.uint8], features: Features) -> MapLevel:
    columns = max(1, math.ceil(image.shape[1] / CELL_SIDE))
    rows_count = max(1, math.ceil(image.shape[0] / CELL_SIDE))
    xy = features.points_xy
    cell = (np.clip((xy[:, 1] // CELL_SIDE).astype(np.int64), 0, rows_count - 1) * columns
            + np.clip((xy[:, 0] // CELL_SIDE).astype(np.int64), 0, columns - 1))
    order = np.argsort(cell, kind='stable')
    bounds = np.searchsorted(cell[order], np.arange(columns * rows_count + 1))
    cells = tuple(order[bounds[i]:bounds[i + 1]].astype(np.int64)
                  for i in range(columns * rows_count))
    return MapLevel(level, image, features, cells, columns)


def _cache_key(gray: NDArray[np.uint8], name: str, params: dict[str, Any],
               reference_pixels: int, levels: int) -> str:
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(gray).tobytes())
    digest.update(str(gray.shape).encode())
    settings = {'algorithm': name, 'params': params, 'reference_pixels': reference_pixels,
                'levels': levels, 'tile': TILE_SIDE, 'overlap': TILE_OVERLAP,
                'step': LEVEL_STEP, 'version': CACHE_VERSION, 'opencv': cv2.__version__}
    digest.update(json.dumps(settings, sort_keys=True, default=str).encode())
    return digest.hexdigest()[:32]


def _read_cache(path: Path, levels: int) -> list[Features] | None:
    """Read the cached features; None if absent or unreadable (then they are detected)."""
    try:
        with np.load(path) as stored:
            out = []
            for level in range(levels):
                rows = stored[f'keypoints_{level}']
                keypoints = tuple(cv2.KeyPoint(float(r[0]), float(r[1]), float(r[2]),
                                               float(r[3]), float(r[4]), int(r[5]), int(r[6]))
                                  for r in rows)
                out.append(Features(keypoints, stored[f'descriptors_{level}']))
            return out
    except (OSError, KeyError, ValueError):
        return None


def _write_cache(path: Path, levels: list[Features]) -> None:
    """Write atomically (a reader never sees half a file); a failure only loses the cache."""
    arrays: dict[str, NDArray[Any]] = {}
    for level, features in enumerate(levels):
        arrays[f'keypoints_{level}'] = np.array(
            [(kp.pt[0], kp.pt[1], kp.size, kp.angle, kp.response, kp.octave, kp.class_id)
             for kp in features.keypoints], np.float64).reshape(-1, 7)
        arrays[f'descriptors_{level}'] = features.descriptors
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix='.npz', delete=False) as out:
            np.savez(out, **arrays)  # type: ignore[arg-type]
        os.replace(out.name, path)
    except OSError:
        pass
