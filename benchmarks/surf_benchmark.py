"""SURF and upright SURF against OpenCV's SIFT and ORB: speed, repeatability, cold start.

    scripts/with_env python benchmarks/surf_benchmark.py [--repeat 15]

- Speed: detect+describe medians on one 752×480 view of the NEON orthophoto, one OpenCV thread,
  every algorithm capped at 2000 keypoints.
- Repeatability (Mikolajczyk et al. 2005 style): of the keypoints of view A whose position
  under the known homography falls inside view B, the fraction with a keypoint of B within
  1.5 px; for rotations of 30, 45, 90° and zooms of 0.5× and 2× about the view's centre.
- Cold start: creating a SURF algorithm in a fresh process with an empty numba cache (compile)
  and again with the cache filled.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

from feature_localizer.core.features import create_feature_algorithm
from feature_localizer.core.footprint import apply_homography
from feature_localizer.sample_data import sample_path

SIZE = (752, 480)
ALGORITHMS = ('SURF', 'USURF', 'SIFT', 'ORB')
TRANSFORMS = [('rotate 30°', 30, 1.0), ('rotate 45°', 45, 1.0), ('rotate 90°', 90, 1.0),
              ('zoom 0.5×', 0, 0.5), ('zoom 2×', 0, 2.0)]


def views(texture: np.ndarray, angle: float, zoom: float) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
    """Return view A, view B and H mapping A's pixels to B's (rotation/zoom about centre)."""
    cx, cy = (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2
    H_a = np.array([[1, 0, 1150 - cx], [0, 1, 1236 - cy], [0, 0, 1.0]])
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    centre = np.array([[1, 0, -cx], [0, 1, -cy], [0, 0, 1.0]])
    H_b_to_a = np.linalg.inv(centre) @ np.array(
        [[c / zoom, -s / zoom, 0], [s / zoom, c / zoom, 0], [0, 0, 1]]) @ centre
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    a = cv2.warpPerspective(texture, H_a, SIZE, flags=flags)
    b = cv2.warpPerspective(texture, H_a @ H_b_to_a, SIZE, flags=flags)
    return a, b, np.linalg.inv(H_b_to_a)


def repeatability(points_a: np.ndarray, points_b: np.ndarray, H: np.ndarray) -> float:
    """Return the fraction of A's keypoints inside B that B re-detects within 1.5 px."""
    projected = apply_homography(H, points_a)
    inside = ((projected[:, 0] >= 0) & (projected[:, 0] <= SIZE[0] - 1)
              & (projected[:, 1] >= 0) & (projected[:, 1] <= SIZE[1] - 1))
    if not inside.any() or len(points_b) == 0:
        return 0.0
    distances = np.linalg.norm(projected[inside][:, None, :] - points_b[None, :, :], axis=2)
    return float((distances.min(axis=1) <= 1.5).mean())


def cold_start() -> tuple[float, float]:
    """Return seconds to create SURF in a fresh process: empty numba cache, then filled."""
    probe = ('import time; t = time.perf_counter(); '
             'from feature_localizer.core.features import create_feature_algorithm; '
             "create_feature_algorithm('SURF'); print(time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        times = [float(subprocess.run([sys.executable, '-c', probe], env=env, check=True,
                                      capture_output=True, text=True).stdout)
                 for _ in range(2)]
    return times[0], times[1]


def main() -> None:
    """Print the three tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=15)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    texture = cv2.imread(str(sample_path('yellowstone_forest.png')), cv2.IMREAD_GRAYSCALE)
    frame = views(texture, 0, 1.0)[0]
    algorithms = {name: create_feature_algorithm(name, max_features=2000)
                  for name in ALGORITHMS}
    print(f'Detect+describe, 752×480, 1 thread, median of {args.repeat} (ms):')
    medians = {}
    for name, algorithm in algorithms.items():
        times = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            features = algorithm.detect_and_compute(frame)
            times.append((time.perf_counter() - start) * 1e3)
        medians[name] = statistics.median(times)
        print(f'  {name:<6} {medians[name]:7.1f} ms  {len(features):5d} keypoints')
    for name in ('SURF', 'USURF', 'ORB'):
        print(f'  {name} / SIFT = {medians[name] / medians["SIFT"]:.2f}')
    print('\nRepeatability (keypoints re-detected within 1.5 px):')
    print('  ' + f"{'':<12}" + ''.join(f'{n:>8}' for n in ALGORITHMS))
    for label, angle, zoom in TRANSFORMS:
        a, b, H = views(texture, angle, zoom)
        row = [repeatability(algorithms[n].detect_and_compute(a).points_xy,
                             algorithms[n].detect_and_compute(b).points_xy, H)
               for n in ALGORITHMS]
        print('  ' + f'{label:<12}' + ''.join(f'{r:>8.2f}' for r in row))
    cold, warm = cold_start()
    print(f'\nCreating SURF in a new process: {cold:.1f} s with an empty numba cache '
          f'(compile), {warm:.2f} s with it filled.')


if __name__ == '__main__':
    main()
