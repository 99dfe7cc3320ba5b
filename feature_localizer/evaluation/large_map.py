"""Flight mode's cost against the map's size: one flight localized on maps grown around its own.

No real map here is 10 000 px a side, so `grown_map` makes one: a square map of the chosen side
with the dataset's map in its centre, at its ground sampling distance, its camera's principal
point moved so every world point keeps its pixel there (the flight's frames meet the same map
on every size). Around it the map is filled, tile by tile (tiles of the map's size), with
another real orthophoto (`SURROUNDINGS`, a meadow, where the flights' maps are forest), each
tile flipped or turned by one of the eight symmetries of the square: as rich in texture and
features as the map, and sharing no ground with it. The surroundings must not be the map's own
imagery (mirrored outwards, or the synthetic world continued by its mirror border): a map whose
ground repeats is ambiguous in earnest, the ratio test finds two nearest neighbours for every
feature of a repeated region and the uniqueness check refuses a placement with a rival one
period away, so a global search on it never fixes.

`compare_map_sizes` runs the flight in flight mode once per side, in one process and one run:
for each, the map index is built cold (an empty cache) and then read from the cache, timed, with
the process's resident memory after it, and the flight's frames are localized in order. The
per-frame time of the frames that ran prior-aided at every side is compared (median ratio
against the first side); global-search frames are reported apart (their cost grows with the
map by design: they search all of it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
import gc
import math
import os
from pathlib import Path
import tempfile

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.features import to_gray_uint8
from feature_localizer.core.flight import FlightLocalizer
from feature_localizer.core.footprint import apply_homography, frame_corners
from feature_localizer.core.localizer import Localizer
from feature_localizer.core.map_index import MapLoadReport
from feature_localizer.core.map_view import MapView
from feature_localizer.evaluation.experiments import sample_image
from feature_localizer.evaluation.run import AlgorithmReport, evaluate, EvaluationInputs, Progress
from feature_localizer.io.dataset import load_dataset
from feature_localizer.resources import resident_mib

#: The sample orthophoto the grown maps' surroundings are made of.
SURROUNDINGS = 'yellowstone_meadow.png'


def grown_map(view: MapView, side: int, surroundings: NDArray[np.uint8] | None = None,
              seed: int = 0) -> MapView:
    """Return ``view`` grown to ``side`` × ``side`` pixels (module docstring).

    ``surroundings`` (default: the `SURROUNDINGS` sample) is resized to the map's size for
    each tile.

    Raises
    ------
    ValueError
        If ``side`` is smaller than the map.

    """
    camera, (left, top) = _grown_camera(view, side)
    height, width = view.image.shape[:2]
    other = sample_image(SURROUNDINGS) if surroundings is None else surroundings
    if view.image.ndim == 2 and other.ndim == 3:
        other = np.asarray(to_gray_uint8(other), np.uint8)
    elif view.image.ndim == 3 and other.ndim == 2:
        other = np.asarray(cv2.cvtColor(other, cv2.COLOR_GRAY2BGR), np.uint8)
    rng = np.random.default_rng(seed)
    canvas = np.zeros((side, side, *view.image.shape[2:]), np.uint8)
    for y0 in range(top % height - height, side, height):
        for x0 in range(left % width - width, side, width):
            tile = cv2.resize(_symmetry(other, int(rng.integers(8))), (width, height),
                              interpolation=cv2.INTER_AREA)
            ys = slice(max(y0, 0), min(y0 + height, side))
            xs = slice(max(x0, 0), min(x0 + width, side))
            canvas[ys, xs] = tile[ys.start - y0:ys.stop - y0, xs.start - x0:xs.stop - x0]
    canvas[top:top + height, left:left + width] = view.image
    return MapView(canvas, camera, view.T_world_cam)


def _symmetry(image: NDArray[np.uint8], which: int) -> NDArray[np.uint8]:
    """One of the eight symmetries of the square (0: the image itself)."""
    turned = np.rot90(image, which % 4)
    return np.ascontiguousarray(turned[:, ::-1] if which >= 4 else turned)


def _grown_camera(view: MapView, side: int) -> tuple[CameraModel, tuple[int, int]]:
    """Return the grown map's camera, and where the original's corner lies in it."""
    width, height = view.camera.size
    if side < max(width, height):
        raise ValueError(f'a grown map must be at least {max(width, height)} px a side '
                         f'(the map is {width}×{height}), got {side}')
    left, top = (side - width) // 2, (side - height) // 2
    K = view.camera.K.copy()
    K[0, 2] += left
    K[1, 2] += top
    return CameraModel(width=side, height=side, K=K, name=view.camera.name), (left, top)


@dataclass(frozen=True)
class MapSizeRun:
    """One algorithm's flight on a map of one size."""

    side: int
    algorithm: str
    cold: MapLoadReport
    cached: MapLoadReport
    #: The process's resident memory with the index loaded, MiB.
    resident_mib: float
    report: AlgorithmReport
    #: Frames whose true footprint lies inside this map with `INSIDE_MARGIN_PX` to spare.
    inside: frozenset[int] = frozenset()


def compare_map_sizes(folder: str | os.PathLike[str], algorithms: Sequence[str],
                      sides: Sequence[int], every: int = 1,
                      progress: Progress | None = None) -> list[MapSizeRun]:
    """Run the flight in ``folder`` in flight mode on maps grown to each of ``sides``.

    Raises
    ------
    ValueError
        For a side smaller than the dataset's map, or an unknown algorithm.

    """
    inputs = EvaluationInputs.of(load_dataset(folder))
    views = {side: grown_map(inputs.map_view, side) for side in sides}  # refused up front
    runs = []
    for algorithm in algorithms:
        for side, view in views.items():
            grown = replace(inputs, map_view=view)
            with tempfile.TemporaryDirectory(prefix='map_index_') as cache:
                localizer = Localizer(view, inputs.undistorter.output, algorithm)
                cold = FlightLocalizer(localizer, cache_dir=cache).index.report
                gc.collect()  # the cold index is gone before the cached one is measured
                held = FlightLocalizer(localizer, cache_dir=cache)
                cached, memory = held.index.report, resident_mib()
                del held
                gc.collect()
                report = evaluate(grown, algorithm, every, progress, mode='flight',
                                  cache_dir=Path(cache), tracking=None)  # detections
            runs.append(MapSizeRun(side, report.algorithm, cold, cached, memory, report,
                                   _inside(grown, report)))
    return runs


#: A footprint this close to a map's edge counts as leaving it (`MapSizeRun.inside`).
INSIDE_MARGIN_PX = 96


def _inside(inputs: EvaluationInputs, report: AlgorithmReport) -> frozenset[int]:
    """Return the frames whose true footprint lies `INSIDE_MARGIN_PX` inside the map.

    The truth only chooses which frames to compare (where a smaller map does not cut the
    window short, so every size does the same work); it is never a prior.
    """
    view, K = inputs.map_view, inputs.undistorter.output.K
    corners = frame_corners(*inputs.undistorter.output.size)
    width, height = view.camera.size
    kept = set()
    for frame in report.frames:
        truth = inputs.ground_truth.track.interpolate(frame.stamp)
        if truth is None:
            continue
        outline = apply_homography(view.homography_from(truth, K), corners)
        if (outline.min() >= INSIDE_MARGIN_PX and outline[:, 0].max() <= width - 1 -
                INSIDE_MARGIN_PX and outline[:, 1].max() <= height - 1 - INSIDE_MARGIN_PX):
            kept.add(frame.index)
    return frozenset(kept)


def _shared(reports: Sequence[AlgorithmReport], mode: str,
            among: frozenset[int] | None = None) -> set[int]:
    """Frames every report ran in ``mode`` (and timed), optionally only those in ``among``."""
    shared = set.intersection(*({f.index for f in r.frames if f.mode == mode
                                 and math.isfinite(f.ms)} for r in reports))
    return shared if among is None else shared & among


def _median_ms(report: AlgorithmReport, frames: set[int]) -> float:
    return (float(np.median([f.ms for f in report.frames if f.index in frames])) if frames
            else math.nan)


def map_size_table(runs: Sequence[MapSizeRun]) -> str:
    """Markdown: load cold and cached, memory, prior-aided and global ms per side, the ratio.

    Prior-aided frames are compared twice: all those every size ran prior-aided, and those of
    them whose footprint lies inside the smallest map (``inside``: where every size does the
    same work; a smaller map than the frame's footprint cuts the window, and the work, short).
    """
    lines = ['| algorithm | map px | features | index MiB | load cold s | load cached s | '
             'resident MiB | prior frames | prior ms | × first | inside frames | inside ms | '
             '× first | global frames | global ms |', '| --- |' + ' ---: |' * 14]
    for algorithm in dict.fromkeys(run.algorithm for run in runs):
        group = [run for run in runs if run.algorithm == algorithm]
        reports = [run.report for run in group]
        prior = _shared(reports, 'prior')
        inside = _shared(reports, 'prior', frozenset.intersection(*(r.inside for r in group)))
        global_ = _shared(reports, 'global')
        first_prior, first_inside = (_median_ms(reports[0], prior),
                                     _median_ms(reports[0], inside))
        for run in group:
            prior_ms, inside_ms = _median_ms(run.report, prior), _median_ms(run.report, inside)
            globals_ = sum(f.mode in ('global', 'lost') for f in run.report.frames)
            lines.append(
                f'| {algorithm} | {run.side}² | {run.cold.features} | '
                f'{run.cold.bytes / 2 ** 20:.0f} | {run.cold.seconds:.1f} | '
                f'{run.cached.seconds:.1f} | {run.resident_mib:.0f} | {len(prior)} | '
                f'{prior_ms:.1f} | {prior_ms / first_prior:.2f} | {len(inside)} | '
                f'{inside_ms:.1f} | {inside_ms / first_inside:.2f} | {globals_} | '
                f'{_median_ms(run.report, global_):.0f} |')
    return '\n'.join(lines)
