"""The thesis's scale and rotation experiments, and a tilt sweep, on views of a real orthophoto.

The NEON orthophoto lies on the ground as the flight room's poster (1.75 mm per texel). In frame
mode (the thesis's set-up) the map is a nadir view by the 752×480 camera from ``MAP_HEIGHT_M``;
in flight mode it is the whole poster at its own resolution (`Scene.wide`: as wide as the
texture allows), and each view gets a prior made from its true pose with a stated error
(`PriorOffset`), which measures the prior-aided stages rather than a flight. A trial renders a
view by the same (undistorted) camera, a little off centre, at a given scale change (frame GSD
over map GSD), yaw difference or tilt from nadir, and localizes it. A trial is *correct* when
the pose is within 2 % of the height and 2° of the truth. The breakdown point is the largest
value up to which every tested value had at least 90 % correct trials.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import math

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.calibration_files import load_camchain
from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.flight import check_mode, FlightLocalizer
from feature_localizer.core.ground_truth import pose_error
from feature_localizer.core.integrity import map_area_in_frame
from feature_localizer.core.localizer import LocalizationResult, Localizer
from feature_localizer.core.map_view import MapView
from feature_localizer.core.prior import nadir_camera_pose, Prior, rotation_about_z
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.evaluation.criteria import is_correct, is_false_fix
from feature_localizer.package_files import package_file
from feature_localizer.sample_data import sample_path
from feature_localizer.sim.camera_renderer import CameraRenderer
from feature_localizer.sim.plane_view import GroundTexture

MAP_HEIGHT_M = 0.4
TEXTURE_GSD_M = 0.00175
#: Height of the wide map's camera (its focal length makes one pixel one texel).
WIDE_MAP_HEIGHT_M = 2.0
SCALES = tuple(float(s) for s in np.arange(0.5, 6.01, 0.25))
#: Flight mode starts finer: a quarter of the map's GSD.
FLIGHT_SCALES = tuple(float(s) for s in np.arange(0.25, 6.01, 0.25))
ANGLES = tuple(float(a) for a in range(0, 181, 15))
TILTS = tuple(float(a) for a in range(0, 46, 5))
KINDS = ('scale', 'rotation', 'tilt')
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
    #: Median share of the views' pixels that see the map.
    coverage: float = 1.0

    @property
    def correct_rate(self) -> float:
        """Correct trials over trials."""
        return self.correct / self.trials if self.trials else 0.0


@dataclass(frozen=True)
class Scene:
    """The experiments' set-up: a ground texture, the camera, and a nadir map of the texture."""

    renderer: CameraRenderer
    map_view: MapView
    #: Views are centred up to this far (m, in x and y) from the map's centre.
    offset_m: float

    @property
    def camera(self) -> CameraModel:
        """The undistorted camera of the views."""
        return self.renderer.camera

    def height_at_scale(self, scale: float) -> float:
        """Height of a nadir view whose GSD is ``scale`` times the map's."""
        return scale * self.map_view.gsd_m * self.camera.mean_focal_px

    def coverage(self, T_world_cam: RigidTransform) -> float:
        """Share of a view's pixels that see the map."""
        H = self.map_view.homography_from(T_world_cam, self.camera.K)
        width, height = self.camera.size
        return map_area_in_frame(H, self.camera.size, self.map_view.camera.size) / (
            (width - 1) * (height - 1))

    @classmethod
    def of(cls, image: NDArray[np.uint8]) -> Scene:
        """Set up a grayscale orthophoto at `TEXTURE_GSD_M`, mapped from `MAP_HEIGHT_M`."""
        camera = load_camchain(package_file('config/camchain.yaml'))['cam1'].model
        renderer = CameraRenderer(GroundTexture(image, TEXTURE_GSD_M), camera)
        T_map = nadir_camera_pose(0.0, 0.0, MAP_HEIGHT_M, 0.0)
        return cls(renderer, MapView(renderer.render(T_map), camera, T_map),
                   0.25 * MAP_HEIGHT_M)

    @classmethod
    def wide(cls, image: NDArray[np.uint8]) -> Scene:
        """Set up the whole orthophoto as the map, one map pixel per texel."""
        camera = load_camchain(package_file('config/camchain.yaml'))['cam1'].model
        texture = GroundTexture(image, TEXTURE_GSD_M)
        renderer = CameraRenderer(texture, camera)
        height, width = image.shape[:2]
        focal = WIDE_MAP_HEIGHT_M / TEXTURE_GSD_M
        map_camera = CameraModel.pinhole(width, height, focal, focal, (width - 1) / 2,
                                         (height - 1) / 2)
        T_map = nadir_camera_pose(0.0, 0.0, WIDE_MAP_HEIGHT_M, 0.0)
        map_image = CameraRenderer(texture, map_camera).render(T_map)
        return cls(renderer, MapView(map_image, map_camera, T_map),
                   0.15 * min(width, height) * TEXTURE_GSD_M)


@dataclass(frozen=True)
class PriorOffset:
    """The error a flight-mode trial's prior has: its true pose moved by these amounts.

    Horizontal position by ``position_rel_height`` of the height in a random direction, height
    by ``height_rel`` of it up or down, yaw by ``yaw_deg`` either way, tilt by ``tilt_deg``
    about a random horizontal axis; the prior's standard deviations are these amounts.
    """

    position_rel_height: float = 0.05
    height_rel: float = 0.05
    yaw_deg: float = 10.0
    tilt_deg: float = 5.0

    def prior(self, truth: RigidTransform, rng: np.random.Generator) -> Prior:
        """Return a prior off ``truth`` by exactly these amounts, in random directions."""
        height = float(truth.t[2])
        direction = rng.uniform(0, 2 * math.pi)
        signs = rng.choice([-1.0, 1.0], 2)
        shift = np.array([math.cos(direction), math.sin(direction), 0.0]) * (
            self.position_rel_height * height)
        shift[2] = signs[0] * self.height_rel * height
        R = (rotation_about_z(signs[1] * self.yaw_deg)
             @ tilted(rng.uniform(0, 360), self.tilt_deg) @ truth.R)
        return Prior(RigidTransform.from_rotation_translation(R, truth.t + shift),
                     max(self.position_rel_height, 1e-3) * height,
                     max(self.height_rel, 1e-3) * height, max(self.yaw_deg, 0.1),
                     max(self.tilt_deg, 0.1), 'truth+error')

    def describe(self) -> str:
        """Describe the offsets, for the results' caption."""
        return (f'prior = truth moved {100 * self.position_rel_height:g} % of height '
                f'sideways, {100 * self.height_rel:g} % in height, {self.yaw_deg:g}° in yaw, '
                f'{self.tilt_deg:g}° in tilt (and that as its σ)')


def tilted(axis_deg: float, angle_deg: float) -> NDArray[np.float64]:
    """Rotation by ``angle_deg`` about the horizontal axis ``axis_deg`` from world x."""
    axis = np.array([math.cos(math.radians(axis_deg)), math.sin(math.radians(axis_deg)), 0.0])
    R, _ = cv2.Rodrigues(axis * math.radians(angle_deg))
    return np.asarray(R, np.float64)


def view_pose(scene: Scene, kind: str, value: float, rng: np.random.Generator
              ) -> RigidTransform:
    """Return a random view of ``kind`` at ``value``, aimed within the scene's offset."""
    dx, dy = rng.uniform(-1.0, 1.0, 2) * scene.offset_m
    height = scene.height_at_scale(value if kind == 'scale' else 1.0)
    yaw = value if kind == 'rotation' else 0.0
    nadir = nadir_camera_pose(dx, dy, height, yaw)
    if kind != 'tilt':
        return nadir
    R = tilted(rng.uniform(0, 360), value) @ nadir.R
    axis = R[:, 2]  # the optical axis keeps aiming at (dx, dy)
    centre = np.array([dx, dy, 0.0]) - (height / -axis[2]) * axis
    return RigidTransform.from_rotation_translation(R, centre)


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
          progress: Callable[[int, int], None] | None = None, mode: str = 'frame',
          offset: PriorOffset | None = None) -> dict[str, list[SweepPoint]]:
    """Run the ``'scale'``, ``'rotation'`` or ``'tilt'`` experiment for each algorithm.

    ``mode`` ``'frame'`` localizes each view against the camera-sized map as the thesis did;
    ``'flight'`` against the wide map, with a prior off the truth by ``offset``.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown experiment '{kind}'; known: {', '.join(KINDS)}")
    check_mode(mode)
    defaults = {'scale': FLIGHT_SCALES if mode == 'flight' else SCALES, 'rotation': ANGLES,
                'tilt': TILTS}
    values = list(values if values is not None else defaults[kind])
    image = sample_image('yellowstone_forest.png')
    scene = Scene.wide(image) if mode == 'flight' else Scene.of(image)
    offset = offset or PriorOffset()
    rng = np.random.default_rng(seed)
    cases = []
    for value in values:
        for _ in range(trials):
            truth = view_pose(scene, kind, value, rng)
            prior = offset.prior(truth, rng) if mode == 'flight' else None
            cases.append((value, truth, scene.renderer.render(truth), prior))
    results: dict[str, list[SweepPoint]] = {}
    done = 0
    for name in algorithms:
        localizer = Localizer(scene.map_view, scene.camera, name)
        flight = FlightLocalizer(localizer) if mode == 'flight' else None
        outcomes: dict[float, list[tuple[bool, int, int, bool, float]]] = {v: [] for v in values}
        for value, truth, frame, prior in cases:
            result: LocalizationResult
            if flight is not None:
                result = flight.localize(frame, 0.0, prior=prior).result
            else:
                result = localizer.localize(frame)
            correct = false = False
            if result.T_world_cam is not None:
                error = pose_error(result.T_world_cam, truth)
                correct = is_correct(error.position_rel_height, error.rotation_deg)
                false = is_false_fix(error.position_rel_height, error.rotation_deg)
            outcomes[value].append((correct, result.matches_ratio, result.inliers, false,
                                    scene.coverage(truth)))
            done += 1
            if progress is not None:
                progress(done, len(cases) * len(algorithms))
        results[localizer.algorithm.name] = [
            SweepPoint(v, len(o), sum(c for c, *_ in o),
                       float(np.median([m for _, m, *_ in o])),
                       float(np.median([i for _, _, i, *_ in o])),
                       sum(f for *_, f, _ in o), float(np.median([c for *_, c in o])))
            for v, o in outcomes.items()]
    return results
