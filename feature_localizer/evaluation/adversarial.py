"""Frames that must not be localized wrongly: the adversarial set of the integrity checks.

The set-up of the scale and rotation experiments (`experiments`: the NEON forest orthophoto on
the ground at 1.75 mm per texel, a nadir map from ``MAP_HEIGHT_M``, the undistorted 752×480
camera), and views a wrong pose is easy to get from:

- ``other_scene``: views of the other orthophoto (the meadow) — the map does not hold them, so
  every fix is false;
- ``blank``: a uniform grey ground with sensor noise — no information, every fix is false;
- ``low_texture``: true views with their contrast cut to 8 % (`LOW_CONTRAST`);
- ``half_covered_map``: a map whose half is covered (flat grey with noise: a tarp over the map
  poster), with views over the covered half;
- ``repeated_texture``: ground and map a 120-texel tile of the orthophoto repeated
  (`TILE_TEXELS`), so that every place looks like the places one period away;
- ``motion_blur``: true views smeared along a random direction over 21 px (`BLUR_PX`).

Every view gets Gaussian sensor noise (σ = 1.5 grey levels) and a random yaw, position and
height (0.9–1.4× the map's). A view is a *false fix* when it is localized but more than 5 % of
the height or 5° off its true pose, or localized at all where there is none (``other_scene``,
``blank``); *correct* as in the experiments (2 %, 2°).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.ground_truth import pose_error
from feature_localizer.core.integrity import IntegrityConfig
from feature_localizer.core.localizer import Localizer
from feature_localizer.core.map_view import MapView
from feature_localizer.core.prior import nadir_camera_pose
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.evaluation.criteria import is_correct, is_false_fix
from feature_localizer.evaluation.experiments import MAP_HEIGHT_M, sample_image, Scene
from feature_localizer.sim.camera_renderer import CameraRenderer

CASES = ('other_scene', 'blank', 'low_texture', 'half_covered_map', 'repeated_texture',
         'motion_blur')
NOISE_GREY = 1.5
LOW_CONTRAST = 0.08
TILE_TEXELS = 120
BLUR_PX = 21
Image = NDArray[np.uint8]


@dataclass(frozen=True)
class AdversarialCase:
    """A map and the views to localize in it; a view's truth is None where it has none."""

    name: str
    map_view: MapView
    views: tuple[tuple[Image, RigidTransform | None], ...]


@dataclass(frozen=True)
class CaseOutcome:
    """One algorithm on one case: counts, and which check rejected how many views."""

    case: str
    algorithm: str
    views: int
    localized: int
    correct: int
    false_fixes: int
    rejected_by: Counter[str] = field(default_factory=Counter)

    def document(self) -> dict[str, object]:
        """Return the JSON object."""
        return {'case': self.case, 'algorithm': self.algorithm, 'views': self.views,
                'localized': self.localized, 'correct': self.correct,
                'false_fixes': self.false_fixes, 'rejected_by': dict(self.rejected_by)}


def build_cases(views: int = 6, seed: int = 0) -> list[AdversarialCase]:
    """Render the adversarial set (module docstring): ``views`` views of each case."""
    rng = np.random.default_rng(seed)
    forest = sample_image('yellowstone_forest.png')
    scene = Scene.of(forest)
    ground, camera, real_map = scene.renderer, scene.camera, scene.map_view
    T_map = real_map.T_world_cam
    poses = [_view_pose(rng) for _ in range(views)]

    def noisy(image: Image) -> Image:
        noise = rng.normal(0.0, NOISE_GREY, image.shape)
        return np.asarray(np.clip(image + noise, 0, 255).round(), np.uint8)

    def true_views(change: Callable[[Image], Image] = lambda image: image,
                   at: Sequence[RigidTransform] = poses,
                   renderer: CameraRenderer = ground) -> tuple[tuple[Image, RigidTransform], ...]:
        return tuple((noisy(change(renderer.render(T))), T) for T in at)

    other = Scene.of(sample_image('yellowstone_meadow.png')).renderer
    grey = np.full(camera.size[::-1], 128, np.uint8)
    covered = real_map.image.copy()
    covered[:, covered.shape[1] // 2:] = noisy(grey)[:, covered.shape[1] // 2:]
    half_width_m = MAP_HEIGHT_M * camera.width / 2 / camera.K[0, 0]  # of the map's ground
    over_covered = [nadir_camera_pose(float(rng.uniform(0.4, 0.7)) * half_width_m,
                                      float(rng.uniform(-0.2, 0.2)) * half_width_m,
                                      float(T.t[2]), float(rng.uniform(0.0, 360.0)))
                    for T in poses]
    tile = forest[1000:1000 + TILE_TEXELS, 1000:1000 + TILE_TEXELS]
    tiled = np.tile(tile, (forest.shape[0] // TILE_TEXELS, forest.shape[1] // TILE_TEXELS))
    repeated = Scene.of(np.ascontiguousarray(tiled)).renderer
    return [
        AdversarialCase('other_scene', real_map,
                        tuple((image, None) for image, _ in true_views(renderer=other))),
        AdversarialCase('blank', real_map, tuple((noisy(grey), None) for _ in poses)),
        AdversarialCase('low_texture', real_map, true_views(_low_contrast)),
        AdversarialCase('half_covered_map', MapView(covered, camera, T_map),
                        true_views(at=over_covered)),
        AdversarialCase('repeated_texture', MapView(repeated.render(T_map), camera, T_map),
                        true_views(renderer=repeated)),
        AdversarialCase('motion_blur', real_map,
                        true_views(lambda image: _motion_blur(image, rng))),
    ]


def run_cases(cases: Sequence[AdversarialCase], algorithms: Sequence[str],
              integrity: IntegrityConfig | None = None,
              progress: Callable[[int, int], None] | None = None) -> list[CaseOutcome]:
    """Localize every view of every case with each algorithm (``integrity``: `Localizer`)."""
    outcomes = []
    total = len(algorithms) * sum(len(c.views) for c in cases)
    done = 0
    for name in algorithms:
        for case in cases:
            camera: CameraModel = case.map_view.camera
            localizer = Localizer(case.map_view, camera, name, integrity=integrity)
            localized = correct = false = 0
            rejected: Counter[str] = Counter()
            for image, truth in case.views:
                result = localizer.localize(image)
                done += 1
                if progress is not None:
                    progress(done, total)
                if result.T_world_cam is None:
                    rejected[result.check or 'none'] += 1
                    continue
                localized += 1
                if truth is None:
                    false += 1
                    continue
                error = pose_error(result.T_world_cam, truth)
                correct += is_correct(error.position_rel_height, error.rotation_deg)
                false += is_false_fix(error.position_rel_height, error.rotation_deg)
            outcomes.append(CaseOutcome(case.name, localizer.algorithm.name, len(case.views),
                                        localized, correct, false, rejected))
    return outcomes


def outcome_table(with_checks: Sequence[CaseOutcome],
                  without_checks: Sequence[CaseOutcome]) -> str:
    """Markdown table, a row per case and algorithm.

    The outcomes with the integrity checks, and the false fixes the same views gave without.
    """
    lines = ['| case | algorithm | views | localized | correct | false fixes | false fixes '
             'without checks | rejected by |',
             '| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |']
    for o, off in zip(with_checks, without_checks, strict=True):
        checks = ', '.join(f'{check} {n}' for check, n in o.rejected_by.most_common())
        lines.append(f'| {o.case} | {o.algorithm} | {o.views} | {o.localized} | {o.correct} | '
                     f'{o.false_fixes} | {off.false_fixes} | {checks or "—"} |')
    return '\n'.join(lines)


def _view_pose(rng: np.random.Generator) -> RigidTransform:
    dx, dy = rng.uniform(-0.2, 0.2, 2) * MAP_HEIGHT_M
    height = MAP_HEIGHT_M * float(rng.uniform(0.9, 1.4))
    return nadir_camera_pose(float(dx), float(dy), height, float(rng.uniform(0.0, 360.0)))


def _low_contrast(image: Image) -> Image:
    mean = float(image.mean())
    return np.asarray(np.clip(mean + (image - mean) * LOW_CONTRAST, 0, 255), np.uint8)


def _motion_blur(image: Image, rng: np.random.Generator) -> Image:
    line = np.zeros((BLUR_PX, BLUR_PX), np.float32)
    line[BLUR_PX // 2, :] = 1.0
    turn = cv2.getRotationMatrix2D((BLUR_PX / 2 - 0.5, BLUR_PX / 2 - 0.5),
                                   float(rng.uniform(0, 180)), 1.0)
    kernel = np.asarray(cv2.warpAffine(line, turn, (BLUR_PX, BLUR_PX)), np.float32)
    return np.asarray(cv2.filter2D(image, -1, kernel / kernel.sum(),
                                   borderType=cv2.BORDER_REFLECT), np.uint8)
