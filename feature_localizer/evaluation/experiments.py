"""The thesis's scale and rotation experiments, on views rendered from a real orthophoto.

The NEON orthophoto lies on the ground as the flight room's poster (1.75 mm per texel); the map
is a nadir view by the 752×480 camera from ``MAP_HEIGHT_M``. A trial renders a nadir frame by
the same (undistorted) camera, a little off centre, at a given scale change (frame height over
map height: frame GSD over map GSD) or yaw difference, and localizes it. A trial is *correct*
when the pose is within 2 % of the height and 2° of the truth. The breakdown point is the
largest value up to which every tested value had at least 90 % correct trials.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.calibration_files import load_camchain
from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.ground_truth import pose_error
from feature_localizer.core.localizer import Localizer
from feature_localizer.core.map_view import MapView
from feature_localizer.evaluation.criteria import is_correct, is_false_fix
from feature_localizer.package_files import package_file
from feature_localizer.sample_data import sample_path
from feature_localizer.sim.camera_renderer import CameraRenderer
from feature_localizer.sim.plane_view import GroundTexture
from feature_localizer.sim.trajectories import nadir_camera_pose

MAP_HEIGHT_M = 0.4
TEXTURE_GSD_M = 0.00175
SCALES = tuple(float(s) for s in np.arange(0.5, 6.01, 0.25))
ANGLES = tuple(float(a) for a in range(0, 181, 15))
REQUIRED_RATE = 0.9


@dataclass(frozen=True)
class SweepPoint:
    """The trials of one algorithm at one value of the swept quantity."""

    value: float
    trials: int
    correct: int
    median_matches: float
    median_inliers: float
    #: Trials localized more than 5 % of the height or 5° off (`criteria.is_false_fix`).
    false_fixes: int = 0

    @property
    def correct_rate(self) -> float:
        """Correct trials over trials."""
        return self.correct / self.trials if self.trials else 0.0


@dataclass(frozen=True)
class Scene:
    """The experiments' set-up: a ground texture, the camera, and its nadir map."""

    renderer: CameraRenderer
    map_view: MapView

    @property
    def camera(self) -> CameraModel:
        """The undistorted camera of the map and of the views."""
        return self.renderer.camera

    @classmethod
    def of(cls, image: NDArray[np.uint8]) -> Scene:
        """Set up a grayscale orthophoto at `TEXTURE_GSD_M`, mapped from `MAP_HEIGHT_M`."""
        camera = load_camchain(package_file('config/camchain.yaml'))['cam1'].model
        renderer = CameraRenderer(GroundTexture(image, TEXTURE_GSD_M), camera)
        T_map = nadir_camera_pose(0.0, 0.0, MAP_HEIGHT_M, 0.0)
        return cls(renderer, MapView(renderer.render(T_map), camera, T_map))


def sample_image(name: str) -> NDArray[np.uint8]:
    """Read a sample orthophoto (`sample_data`) in grayscale."""
    path = sample_path(name)
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise OSError(f'cannot read {path}')
    return np.asarray(image, np.uint8)


def breakdown(points: Sequence[SweepPoint], start: float) -> float | None:
    """Largest value reached from ``start`` outwards with every point at ≥ 90 % correct.

    Values are walked in order away from ``start`` (upwards); None if ``start`` itself fails.
    """
    best = None
    for point in sorted((p for p in points if p.value >= start), key=lambda p: p.value):
        if point.correct_rate < REQUIRED_RATE:
            break
        best = point.value
    return best


def sweep(kind: str, algorithms: Sequence[str], values: Sequence[float] | None = None,
          trials: int = 4, seed: int = 0,
          progress: Callable[[int, int], None] | None = None) -> dict[str, list[SweepPoint]]:
    """Run the ``'scale'`` or ``'rotation'`` experiment for each algorithm."""
    if kind not in ('scale', 'rotation'):
        raise ValueError(f"unknown experiment '{kind}'; known: scale, rotation")
    values = list(values if values is not None else (SCALES if kind == 'scale' else ANGLES))
    scene = Scene.of(sample_image('yellowstone_forest.png'))
    renderer, camera, map_view = scene.renderer, scene.camera, scene.map_view
    rng = np.random.default_rng(seed)
    cases = []
    for value in values:
        for _ in range(trials):
            dx, dy = rng.uniform(-0.25, 0.25, 2) * MAP_HEIGHT_M  # stay over the map's area
            height = MAP_HEIGHT_M * (value if kind == 'scale' else 1.0)
            yaw = value if kind == 'rotation' else 0.0
            truth = nadir_camera_pose(dx, dy, height, yaw)
            cases.append((value, truth, renderer.render(truth)))
    results: dict[str, list[SweepPoint]] = {}
    done = 0
    for name in algorithms:
        localizer = Localizer(map_view, camera, name)
        outcomes: dict[float, list[tuple[bool, int, int, bool]]] = {v: [] for v in values}
        for value, truth, frame in cases:
            result = localizer.localize(frame)
            correct = false = False
            if result.T_world_cam is not None:
                error = pose_error(result.T_world_cam, truth)
                correct = is_correct(error.position_rel_height, error.rotation_deg)
                false = is_false_fix(error.position_rel_height, error.rotation_deg)
            outcomes[value].append((correct, result.matches_ratio, result.inliers, false))
            done += 1
            if progress is not None:
                progress(done, len(cases) * len(algorithms))
        results[localizer.algorithm.name] = [
            SweepPoint(v, len(o), sum(c for c, _, _, _ in o),
                       float(np.median([m for _, m, _, _ in o])),
                       float(np.median([i for _, _, i, _ in o])), sum(f for *_, f in o))
            for v, o in outcomes.items()]
    return results
