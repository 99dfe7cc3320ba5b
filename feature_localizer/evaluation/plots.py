"""The evaluation's figures (matplotlib, written as PNG, no display needed).

- ``counts_ALGORITHM.png``: map features, frame features, ratio-test matches and inliers over
  the frame index (the thesis's Fig. 5.2).
- ``matches_vs_scale.png``: ratio-test matches and inliers against the scale change between
  frame and map (frame GSD over map GSD; the thesis's Fig. 5.3), every algorithm.
- ``matches_vs_yaw.png``: the same against the yaw difference between frame and map.
- ``position_error.png``: position error over time.
- ``trajectory.png``: estimated and true camera positions, top down, on the map image.

And the figures of two commands: ``experiment --plot`` (`write_sweep_figure`) and ``mpp
--plot`` (`write_mpp_figure`, the thesis's Fig. 5.4).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
from matplotlib.figure import Figure  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from feature_localizer.core.footprint import (
    apply_homography,  # noqa: E402
    plane_to_image,  # noqa: E402
)
from feature_localizer.core.map_view import MapView  # noqa: E402
from feature_localizer.core.meters_per_pixel import NadirCamera  # noqa: E402
from feature_localizer.evaluation.experiments import REQUIRED_RATE, SweepPoint  # noqa: E402
from feature_localizer.evaluation.run import AlgorithmReport  # noqa: E402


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


def write_sweep_figure(path: str | Path, kind: str,
                       results: Mapping[str, Sequence[SweepPoint]]) -> Path:
    """Correct % and median matches against the swept value per algorithm (``experiment``)."""
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for name, points in results.items():
        x = [p.value for p in points]
        top.plot(x, [100 * p.correct_rate for p in points], 'o-', markersize=3, label=name)
        bottom.plot(x, [p.median_matches for p in points], 'o-', markersize=3, label=name)
    top.axhline(100 * REQUIRED_RATE, color='grey', linestyle='--', linewidth=0.8)
    top.set_ylabel('correct localizations (%)')
    bottom.set_ylabel('median ratio-test matches')
    bottom.set_xlabel('scale change, frame GSD / map GSD' if kind == 'scale'
                      else 'yaw difference between frame and map (deg)')
    top.set_title(f'{kind} experiment on the rendered orthophoto')
    for axes in (top, bottom):
        axes.grid(alpha=0.3)
    top.legend(loc='best')
    return save_figure(figure, path)


def write_mpp_figure(path: str | Path, camera: NadirCamera, top: float,
                     orbital_mpp: float) -> Path:
    """Metres per pixel against height up to ``top``, the orbital resolution's height marked.

    The thesis's Fig. 5.4 (``mpp --plot``).
    """
    match = camera.height_for(orbital_mpp)
    heights = np.linspace(0.0, top, 200)
    figure, axes = plt.subplots(figsize=(7, 4.5))
    axes.plot(heights, [camera.meters_per_pixel(h) for h in heights],
              label=f'camera, f = {camera.focal_px:g} px')
    axes.axhline(orbital_mpp, color='grey', linestyle='--', label=f'orbital {orbital_mpp:g} m/px')
    axes.plot([match], [orbital_mpp], 'o', color='black')
    axes.annotate(f'{match:.1f} m', (match, orbital_mpp), textcoords='offset points',
                  xytext=(8, -14))
    axes.set_xlabel('height above ground (m)')
    axes.set_ylabel('meters per pixel')
    axes.set_title('Ground resolution against height')
    axes.grid(alpha=0.3)
    axes.legend(loc='upper left')
    return save_figure(figure, path)
