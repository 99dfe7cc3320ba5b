"""Descriptor matching: k-NN (k = 2) with Lowe's ratio test, optional mutual check.

The map's descriptors are given once (`DescriptorMatcher.set_map`) and indexed once; each frame
is then matched against them. Brute force or FLANN (randomised KD-trees for float descriptors,
LSH for binary ones, Muja & Lowe 2009) is chosen by the descriptor type.

Guided matching (`DescriptorMatcher.match_near`; Hartley & Zisserman 2004, "Multiple View
Geometry", §11.8, as "search by projection" in visual SLAM): when a prior predicts where each
frame feature lies in the map, only map features within a radius of that prediction are its
candidates, and the ratio test compares the best two of those. A descriptor that resembles
many across the window, but only one near its predicted place, is then kept, and one that
resembles something far away cannot be matched to it. The search itself only visits the map
features in a grid neighbourhood of each prediction, so it costs what lies near the
predictions, not the whole window.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

#: Matching back-ends.
METHODS = ('bruteforce', 'flann')
#: Nearest neighbours in descriptor space a guided match looks among for the ones near its
#: predicted place; beyond them, the k-th distance bounds the second-best near one from below.
GUIDED_NEIGHBOURS = 10
#: Seed of the random number generator FLANN builds its index from (`DescriptorMatcher.set_map`).
FLANN_SEED = 20091
#: Smallest side of the grid cells guided matching searches in, pixels: a frame descriptor's
#: candidates are the map features in the 3 × 3 cells around its predicted place.
GUIDED_CELL_MIN_PX = 64.0


@dataclass(frozen=True)
class MatcherConfig:
    """Settings of the matcher.

    Attributes
    ----------
    ratio : float
        Lowe's ratio test (Lowe 2004): keep a match whose best distance is below ``ratio`` times
        the second best. 0.75 as in the thesis.
    mutual : bool
        Keep only matches that are also the best in the other direction (cross-check).
    method : {'bruteforce', 'flann'}
        Exhaustive search or approximate nearest neighbours.

    """

    ratio: float = 0.75
    mutual: bool = False
    method: str = 'bruteforce'

    def __post_init__(self) -> None:
        """Refuse settings outside their ranges."""
        if not 0.0 < self.ratio <= 1.0:
            raise ValueError(f'ratio must be in (0, 1], got {self.ratio}')
        if self.method not in METHODS:
            raise ValueError(f"unknown matching method '{self.method}'; known: "
                             f"{', '.join(METHODS)}")


@dataclass(frozen=True)
class Matches:
    """Index pairs of matched keypoints, with their descriptor distances.

    Attributes
    ----------
    frame_idx, map_idx : ndarray, shape (M,), int64
        Row of the frame's and of the map's keypoint.
    distance : ndarray, shape (M,), float32

    """

    frame_idx: NDArray[np.int64]
    map_idx: NDArray[np.int64]
    distance: NDArray[np.float32]

    def __len__(self) -> int:
        """Return the number of matches."""
        return len(self.frame_idx)


class DescriptorMatcher:
    """Matches frame descriptors against the map descriptors given once."""

    def __init__(self, norm: int, config: MatcherConfig | None = None) -> None:
        self.norm = norm
        self.config = config or MatcherConfig()
        self._binary = norm in (cv2.NORM_HAMMING, cv2.NORM_HAMMING2)
        self._map_descriptors: NDArray[Any] | None = None
        self._forward: Any = None

    def set_map(self, descriptors: NDArray[Any]) -> None:
        """Index the map's descriptors (shape (N, D)); called once per map and algorithm."""
        self._map_descriptors = self._prepared(descriptors)
        self._forward = self._new_matcher()
        if len(self._map_descriptors):
            self._forward.add([self._map_descriptors])
            if self.config.method == 'flann':
                # its randomised trees and hash tables draw from OpenCV's random number
                # generator (the calling thread's): seeded, a run builds the same index and
                # repeats its matches
                cv2.setRNGSeed(FLANN_SEED)
            self._forward.train()

    def match(self, descriptors: NDArray[Any]) -> Matches:
        """Ratio-test (and, if configured, mutual) matches of a frame's descriptors to the map."""
        if self._map_descriptors is None:
            raise RuntimeError('set_map() must be called before match()')
        frame = self._prepared(descriptors)
        if len(frame) == 0 or len(self._map_descriptors) < 2:
            return _empty()
        pairs = self._forward.knnMatch(frame, k=2)
        kept = [(p[0].queryIdx, p[0].trainIdx, p[0].distance) for p in pairs
                if len(p) == 2 and p[0].distance < self.config.ratio * p[1].distance]
        if not kept:
            return _empty()
        frame_idx, map_idx, distance = (np.array(column) for column in zip(*kept, strict=True))
        return self._checked(frame, frame_idx, map_idx, distance)

    def match_near(self, descriptors: NDArray[Any], predicted_xy: NDArray[np.float64],
                   map_xy: NDArray[np.float64], radius: float) -> Matches:
        """Guided ratio-test matches (module docstring).

        ``predicted_xy`` (M × 2) is where each frame descriptor's keypoint is predicted in the
        map's pixels, ``map_xy`` (N × 2) where the map's keypoints are; a map keypoint more
        than ``radius`` pixels from the prediction is not a candidate.
        """
        if self._map_descriptors is None:
            raise RuntimeError('set_map() must be called before match_near()')
        frame = self._prepared(descriptors)
        k = min(GUIDED_NEIGHBOURS, len(self._map_descriptors))
        if len(frame) == 0 or k < 2:
            return _empty()
        predicted = np.asarray(predicted_xy, np.float64).reshape(-1, 2)
        points = np.asarray(map_xy, np.float64).reshape(-1, 2)
        train, distance = self._nearest_in_neighbourhoods(frame, predicted, points, radius)
        offset = points[np.maximum(train, 0)] - predicted[:, None, :]
        near = (train >= 0) & (np.einsum('nkj,nkj->nk', offset, offset) <= radius * radius)
        first = np.argmax(near, axis=1)
        rows = np.arange(len(frame))
        has_first = near[rows, first]
        later = near.copy()
        later[rows, first] = False
        second = np.argmax(later, axis=1)
        # the second-best near one; else (none among the k) at least the k-th distance, or
        # (the neighbourhood held fewer than k) its farthest candidate's
        farthest = np.max(np.where(np.isfinite(distance), distance, -np.inf), axis=1)
        bound = np.where(np.isfinite(distance[:, -1]), distance[:, -1], farthest)
        second_distance = np.where(later[rows, second], distance[rows, second], bound)
        best_distance = distance[rows, first]
        keep = has_first & (best_distance < self.config.ratio * second_distance)
        if not keep.any():
            return _empty()
        return self._checked(frame, rows[keep], train[rows, first][keep], best_distance[keep])

    def _nearest_in_neighbourhoods(self, frame: NDArray[Any], predicted: NDArray[np.float64],
                                   points: NDArray[np.float64], radius: float
                                   ) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
        """Return each frame descriptor's nearest map descriptors in its neighbourhood.

        `GUIDED_NEIGHBOURS` of them (rows and distances; -1 and inf where fewer). The
        neighbourhood is the 3 × 3 block of grid cells (side at least ``radius``) around
        the cell of its predicted place: it holds every map feature within ``radius`` of it,
        and the search costs the neighbourhood's features, not the map's. Cells of side
        ``radius`` rather than twice that: a quarter of the candidates, and the distances
        come as arrays (`cv2.batchDistance`), not one Python object per neighbour; a
        prior-aided ORB detection on survey_30hz matched in 19 ms against 36 (median).
        """
        assert self._map_descriptors is not None
        k = GUIDED_NEIGHBOURS
        train = np.full((len(frame), k), -1, np.int64)
        distance = np.full((len(frame), k), np.inf, np.float32)
        side = max(radius, GUIDED_CELL_MIN_PX)
        map_cells = np.floor(points / side).astype(np.int64)
        order = np.lexsort((map_cells[:, 1], map_cells[:, 0]))
        cells, starts, counts = np.unique(map_cells[order], axis=0, return_index=True,
                                          return_counts=True)
        by_cell = {(int(x), int(y)): order[start:start + count]
                   for (x, y), start, count in zip(cells, starts, counts, strict=True)}
        query_cells, group = np.unique(np.floor(predicted / side).astype(np.int64), axis=0,
                                       return_inverse=True)
        rows_of = np.argsort(group.ravel(), kind='stable')
        bounds = np.searchsorted(group.ravel()[rows_of], np.arange(len(query_cells) + 1))
        distance_type = cv2.CV_32S if self._binary else cv2.CV_32F
        for index, (x, y) in enumerate(query_cells):
            parts = [by_cell[x + dx, y + dy] for dx in (-1, 0, 1) for dy in (-1, 0, 1)
                     if (x + dx, y + dy) in by_cell]
            candidates = np.concatenate(parts) if parts else np.zeros(0, np.int64)
            if len(candidates) < 2:
                continue
            rows = rows_of[bounds[index]:bounds[index + 1]]
            count = min(k, len(candidates))
            nearest, found = cv2.batchDistance(frame[rows], self._map_descriptors[candidates],
                                               distance_type, normType=self.norm, K=count)
            train[rows, :count] = candidates[found]
            distance[rows, :count] = nearest
        return train, distance

    def _checked(self, frame: NDArray[Any], frame_idx: NDArray[Any], map_idx: NDArray[Any],
                 distance: NDArray[Any]) -> Matches:
        """Return the matches, cross-checked if configured."""
        assert self._map_descriptors is not None
        if self.config.mutual:
            candidates = np.unique(map_idx)
            best_frame_for_map = np.full(len(self._map_descriptors), -1)
            for m in self._new_matcher().match(self._map_descriptors[candidates], frame):
                best_frame_for_map[candidates[m.queryIdx]] = m.trainIdx
            agree = best_frame_for_map[map_idx] == frame_idx
            frame_idx, map_idx, distance = frame_idx[agree], map_idx[agree], distance[agree]
        return Matches(np.asarray(frame_idx, np.int64), np.asarray(map_idx, np.int64),
                       np.asarray(distance, np.float32))

    def _prepared(self, descriptors: NDArray[Any]) -> NDArray[Any]:
        if self._binary:
            return np.ascontiguousarray(descriptors, dtype=np.uint8)
        return np.ascontiguousarray(descriptors, dtype=np.float32)

    def _new_matcher(self) -> Any:
        if self.config.method == 'bruteforce':
            return cv2.BFMatcher(self.norm, crossCheck=False)
        index: dict[str, bool | int | float | str]
        if self._binary:
            index = {'algorithm': 6, 'table_number': 6, 'key_size': 12, 'multi_probe_level': 1}
        else:
            index = {'algorithm': 1, 'trees': 4}
        return cv2.FlannBasedMatcher(index, {'checks': 64})


def _empty() -> Matches:
    return Matches(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float32))
