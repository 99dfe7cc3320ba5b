"""The evaluation's figures (matplotlib, written as PNG, no display needed).

- ``counts_ALGORITHM.png``: map features, frame features, ratio-test matches and inliers over
  the frame index (the thesis's Fig. 5.2).
- ``matches_vs_scale.png``: ratio-test matches and inliers against the scale change between
  frame and map (frame GSD over map GSD; the thesis's Fig. 5.3), every algorithm.
- ``matches_vs_yaw.png``: the same against the yaw difference between frame and map.
- ``position_error.png``: position error over time.
- ``trajectory.png``: estimated and true camera positions, top down, on the map image.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
from matplotlib.figure import Figure  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from feature_localizer.core.footprint import apply_homography  # noqa: E402
from feature_localizer.core.map_view import MapView  # noqa: E402
from feature_localizer.evaluation.run import AlgorithmReport  # noqa: E402
from feature_localizer.sim.plane_view import plane_to_image  # noqa: E402


def write_plots(folder: Path, reports: Sequence[AlgorithmReport], map_view: MapView,
                title: str = '') -> list[Path]:
    """Write every figure of the module docstring into ``folder``; return their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    written = [_counts(folder, report, title) for report in reports]
    written.append(_against(folder, reports, 'scale', title))
    written.append(_against(folder, reports, 'yaw', title))
    written.append(_position_error(folder, reports, title))
    written.append(_trajectory(folder, reports, map_view, title))
    return written


def save_figure(figure: Figure, path: str | Path) -> Path:
    """Lay out, write as PNG and close a figure; return its path."""
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return Path(path)


def _counts(folder: Path, report: AlgorithmReport, title: str) -> Path:
    figure, axes = plt.subplots(figsize=(9, 4))
    index = [f.index for f in report.frames]
    for name, label in (('features_map', 'map features'), ('features_frame', 'frame features'),
                        ('matches_ratio', 'ratio-test matches'), ('inliers', 'inliers')):
        axes.plot(index, [getattr(f, name) for f in report.frames], label=label)
    axes.set_xlabel('frame index')
    axes.set_ylabel('count')
    axes.set_title(f'{title} {report.algorithm}: features, matches, inliers per frame'.strip())
    axes.legend(loc='best')
    axes.grid(alpha=0.3)
    return save_figure(figure, folder / f"counts_{report.algorithm.replace('+', '_')}.png")


def _against(folder: Path, reports: Sequence[AlgorithmReport], kind: str, title: str) -> Path:
    figure, axes = plt.subplots(figsize=(8, 4.5))
    for report in reports:
        if kind == 'scale':
            x = np.array([1.0 / f.scale if f.scale > 0 else np.nan for f in report.frames])
        else:
            x = np.array([abs(f.yaw_diff_deg) for f in report.frames])
        order = np.argsort(x)
        matches = np.array([f.matches_ratio for f in report.frames])[order]
        line = axes.plot(x[order], matches, '.', markersize=3, label=report.algorithm)[0]
        inliers = np.array([f.inliers for f in report.frames])[order]
        axes.plot(x[order], inliers, '-', color=line.get_color(), alpha=0.5, linewidth=0.8)
    axes.set_xlabel('scale change, frame GSD / map GSD' if kind == 'scale'
                    else '|yaw difference| between frame and map (deg)')
    axes.set_ylabel('matches (dots), inliers (lines)')
    axes.set_title(f'{title} matches against {kind}'.strip())
    axes.legend(loc='best', markerscale=3)
    axes.grid(alpha=0.3)
    return save_figure(figure, folder / f'matches_vs_{kind}.png')


def _position_error(folder: Path, reports: Sequence[AlgorithmReport], title: str) -> Path:
    figure, axes = plt.subplots(figsize=(9, 4))
    for report in reports:
        errors = [(f.stamp, f.position_error_rel_height) for f in report.frames
                  if f.position_error_rel_height is not None]
        if errors:
            t0 = report.frames[0].stamp
            axes.plot([t - t0 for t, _ in errors], [100 * e for _, e in errors], '.-',
                      markersize=3, linewidth=0.7, label=report.algorithm)
    axes.set_xlabel('time (s)')
    axes.set_ylabel('position error (% of height)')
    axes.set_title(f'{title} position error against mocap ground truth'.strip())
    axes.legend(loc='best')
    axes.grid(alpha=0.3)
    return save_figure(figure, folder / 'position_error.png')


def _trajectory(folder: Path, reports: Sequence[AlgorithmReport], map_view: MapView,
                title: str) -> Path:
    world_to_map = plane_to_image(map_view.camera.K, map_view.T_world_cam)
    figure, axes = plt.subplots(figsize=(8, 8 * map_view.camera.height / map_view.camera.width))
    image = map_view.image if map_view.image.ndim == 2 else map_view.image[:, :, ::-1]
    axes.imshow(image, cmap='gray')
    if reports:
        truth = np.array([f.T_world_true.t[:2] for f in reports[0].frames
                          if f.T_world_true is not None]).reshape(-1, 2)
        pixels = apply_homography(world_to_map, truth)
        axes.plot(pixels[:, 0], pixels[:, 1], 'w-', linewidth=2, label='ground truth')
    for report in reports:
        estimated = np.array([f.T_world_est.t[:2] for f in report.frames
                              if f.T_world_est is not None]).reshape(-1, 2)
        if len(estimated):
            pixels = apply_homography(world_to_map, estimated)
            axes.plot(pixels[:, 0], pixels[:, 1], '.', markersize=3, label=report.algorithm)
    axes.set_xlim(0, map_view.camera.width)
    axes.set_ylim(map_view.camera.height, 0)
    axes.set_title(f'{title} camera positions on the map (top down)'.strip())
    axes.legend(loc='best', markerscale=3)
    axes.axis('off')
    return save_figure(figure, folder / 'trajectory.png')
