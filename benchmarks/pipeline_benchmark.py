"""Per-stage timing of the localization pipeline, and the choice of robust estimator.

Run in the project environment (one OpenCV thread, as on one core):

    scripts/with_env python benchmarks/pipeline_benchmark.py [--repeat 30]

1. For each algorithm, a 752×480 frame rendered from the NEON orthophoto is localized against a
   precomputed 1280×960 map `--repeat` times; the median of every stage and of the whole is
   printed. OpenCV's own SIFT detect+describe on the same frame is timed beside ours.
2. Over the rendered-grid poses of the tests, each robust estimator is run with ORB: success
   rate, median and worst position error, median homography time.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import cv2
import numpy as np

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.homography import HomographyConfig
from feature_localizer.core.localizer import Localizer, STAGES
from feature_localizer.core.map_view import MapView
from feature_localizer.core.matching import MatcherConfig
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.sample_data import NEON_GSD_M, sample_path
from feature_localizer.sim.camera_renderer import render_view
from feature_localizer.sim.plane_view import GroundTexture

NADIR = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])
MAP_CAMERA = CameraModel.pinhole(1280, 960, 600.0, 600.0, 639.5, 479.5)
FRAME_CAMERA = CameraModel.pinhole(752, 480, 458.654, 457.296, 367.215, 248.375)
#: (algorithm, matcher) rows of the stage table.
ROWS = [(name, 'bruteforce') for name in ('ORB', 'SIFT', 'AKAZE', 'BRISK', 'ORB+BEBLID',
                                          'ORB+TEBLID', 'BRISK+FREAK')]
ROWS += [('ORB', 'flann'), ('SIFT', 'flann')]
ESTIMATORS = ('RANSAC', 'MAGSAC', 'USAC_DEFAULT', 'USAC_ACCURATE', 'LMEDS')


def rotation(axis: str, degrees: float) -> np.ndarray:
    """Return the rotation matrix about a coordinate axis."""
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return {'x': np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            'y': np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            'z': np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def pose(yaw: float, roll: float, pitch: float, height: float) -> RigidTransform:
    """Return the pose of a downward camera with body yaw, roll and pitch (degrees)."""
    R = rotation('z', yaw) @ rotation('y', pitch) @ rotation('x', roll) @ NADIR
    return RigidTransform(R, np.array([3.0, -2.0, height]))


def stage_table(map_view: MapView, texture: GroundTexture, repeat: int) -> None:
    """Print the median time of every stage per algorithm, and SIFT against OpenCV's."""
    frame = render_view(texture, FRAME_CAMERA, pose(40, 5, -3, 55.0))
    print(f'\nPer-stage median ms over {repeat} runs (752×480 frame, map precomputed, '
          f'{cv2.getNumThreads()} OpenCV thread):')
    print(f"{'algorithm':<13}{'matcher':<11}" + ''.join(f'{s:>11}' for s in STAGES)
          + f"{'features':>9}{'inliers':>9}")
    for name, method in ROWS:
        localizer = Localizer(map_view, FRAME_CAMERA, name, matcher=MatcherConfig(method=method))
        runs = [localizer.localize(frame) for _ in range(repeat)]
        medians = [statistics.median(r.timings_ms.get(s, 0.0) for r in runs) for s in STAGES]
        print(f'{name:<13}{method:<11}' + ''.join(f'{m:>11.1f}' for m in medians)
              + f'{runs[-1].features_frame:>9}{runs[-1].inliers:>9}')
    ours = Localizer(map_view, FRAME_CAMERA, 'SIFT').algorithm
    opencv = cv2.SIFT_create(2000)
    ours_ms, opencv_ms = [], []
    for _ in range(repeat):
        start = time.perf_counter()
        opencv.detectAndCompute(frame, None)
        opencv_ms.append((time.perf_counter() - start) * 1e3)
        start = time.perf_counter()
        ours.detect_and_compute(frame)
        ours_ms.append((time.perf_counter() - start) * 1e3)
    o, c = statistics.median(ours_ms), statistics.median(opencv_ms)
    print(f'SIFT detect+describe: ours {o:.1f} ms, OpenCV SIFT_create(2000) {c:.1f} ms '
          f'(ratio {o / c:.2f})')


def estimator_table(map_view: MapView, texture: GroundTexture) -> None:
    """Print success, accuracy and time of each robust estimator over the pose grid."""
    grid = [(yaw, roll, pitch, scale) for yaw in range(0, 360, 60)
            for roll, pitch in ((0, 0), (10, 0), (0, -10), (7, 7)) for scale in (0.7, 1.0, 1.5)]
    frames = [(render_view(texture, FRAME_CAMERA, pose(y, r, p, 60 * s)), pose(y, r, p, 60 * s))
              for y, r, p, s in grid]
    print(f'\nRobust estimators with ORB over {len(frames)} rendered poses:')
    print(f"{'estimator':<14}{'localized':>10}{'median err %':>14}{'worst err %':>13}"
          f"{'median H ms':>13}{'inliers':>9}")
    for estimator in ESTIMATORS:
        localizer = Localizer(map_view, FRAME_CAMERA, 'ORB',
                              homography=HomographyConfig(method=estimator))
        errors, times, inliers = [], [], []
        for frame, truth in frames:
            result = localizer.localize(frame)
            times.append(result.timings_ms.get('homography', 0.0))
            inliers.append(result.inliers)
            if result.localized:
                errors.append(100 * np.linalg.norm(result.T_world_cam.t - truth.t) / truth.t[2])
        print(f'{estimator:<14}{len(errors):>6}/{len(frames):<3}'
              f'{statistics.median(errors):>14.3f}{max(errors):>13.3f}'
              f'{statistics.median(times):>13.2f}{statistics.median(inliers):>9.0f}')


def main() -> None:
    """Run both tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=30)
    parser.add_argument('--threads', type=int, default=1)
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)
    texture = GroundTexture(
        cv2.imread(str(sample_path('yellowstone_forest.png')), cv2.IMREAD_GRAYSCALE), NEON_GSD_M)
    T_world_map = RigidTransform(NADIR, np.array([0.0, 0.0, 60.0]))
    map_view = MapView(render_view(texture, MAP_CAMERA, T_world_map), MAP_CAMERA, T_world_map)
    stage_table(map_view, texture, args.repeat)
    estimator_table(map_view, texture)


if __name__ == '__main__':
    main()
