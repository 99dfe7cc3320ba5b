"""The map: an image of the ground plane taken by a known camera from a known pose."""

from __future__ import annotations

from dataclasses import dataclass
import math
import os

import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.camera_model import CameraModel, mean_focal_length
from feature_localizer.core.footprint import plane_to_image
from feature_localizer.core.rigid_transform import FloatArray, RigidTransform
from feature_localizer.core.yaml_config import load_yaml_mapping, read_matrix
from feature_localizer.errors import ConfigError

#: The world's up direction; the ground plane is z = 0.
UP = np.array([0.0, 0.0, 1.0])


class MapPoseError(ValueError):
    """The map camera's pose cannot have taken a map of the ground; ``key`` is to blame."""

    def __init__(self, key: str, reason: str) -> None:
        self.key = key
        super().__init__(reason)


@dataclass(frozen=True)
class MapView:
    """The map image with the undistorted camera that took it and that camera's world pose.

    Attributes
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
    camera : CameraModel
        Pinhole model of the map image (no distortion), of the image's size.
    T_world_cam : RigidTransform
        Pose of the map camera's optical frame in the world frame (z up, ground z = 0).

    """

    image: NDArray[np.uint8]
    camera: CameraModel
    T_world_cam: RigidTransform

    def __post_init__(self) -> None:
        """Check that the camera fits the image and sees the ground from above.

        Raises
        ------
        ValueError
            If the camera model does not fit the image; `MapPoseError` if the pose is wrong.

        """
        height, width = self.image.shape[:2]
        if (width, height) != self.camera.size:
            raise ValueError(f'map image is {width}×{height}, its camera model '
                             f'{self.camera.width}×{self.camera.height}')
        if self.camera.is_distorted:
            raise ValueError('the map camera model must be undistorted')
        if self.plane_distance <= 0:
            raise MapPoseError('position', 'the map camera must be above the ground plane '
                               f'(z > 0), got z = {self.plane_distance:g}')
        if self.normal_in_camera[2] <= 0:
            raise MapPoseError('orientation', 'the map camera does not look at the ground '
                               '(its optical axis must point down, z < 0 in the world)')

    @property
    def plane_distance(self) -> float:
        """Distance of the map camera to the ground plane, metres."""
        return float(self.T_world_cam.t[2])

    @property
    def normal_in_camera(self) -> FloatArray:
        """Ground normal in the map camera frame, pointing from the camera to the ground."""
        normal: FloatArray = self.T_world_cam.R.T @ -UP
        return normal

    @property
    def gsd_m(self) -> float:
        """The map's ground metres per pixel along its optical axis."""
        return _axis_gsd(self.T_world_cam, self.camera.K)

    def homography_from(self, T_world_frame: RigidTransform, K_frame: FloatArray) -> FloatArray:
        """Frame pixels → map pixels for a camera ``K_frame`` at ``T_world_frame``.

        Normalized to ``H[2, 2] = 1``.
        """
        H = (plane_to_image(self.camera.K, self.T_world_cam)
             @ np.linalg.inv(plane_to_image(K_frame, T_world_frame)))
        return np.asarray(H / H[2, 2], np.float64)

    def scale_change(self, T_world_frame: RigidTransform, K_frame: FloatArray) -> float:
        """Frame GSD over map GSD for a frame camera at ``T_world_frame`` (above 1: coarser).

        Each camera's ground metres per pixel along its optical axis: its distance to the
        ground along the axis over its mean focal length; inf where the axis misses the ground.
        """
        return _axis_gsd(T_world_frame, K_frame) / self.gsd_m


def _axis_gsd(T_world_cam: RigidTransform, K: FloatArray) -> float:
    down = -float(T_world_cam.R[2, 2])
    distance = float(T_world_cam.t[2]) / down if down > 1e-6 else math.inf
    return distance / mean_focal_length(K)


def load_map_pose(path: str | os.PathLike[str]) -> RigidTransform:
    """Read ``map_pose.yaml``: ``position: [x, y, z]`` and ``orientation: [x, y, z, w]``.

    Raises
    ------
    ConfigError
        Naming the file and the key: missing, wrong length, zero quaternion.

    """
    doc = load_yaml_mapping(path)
    position = read_matrix(doc, 'position', (3,), path)
    orientation = read_matrix(doc, 'orientation', (4,), path)
    try:
        return RigidTransform.from_pose(position, orientation)
    except ValueError as err:
        raise ConfigError(path, 'orientation', str(err)) from err


def map_pose_document(T_world_cam: RigidTransform) -> dict[str, list[float]]:
    """Return the ``map_pose.yaml`` document of a map camera pose (`load_map_pose` reads it)."""
    return {'position': [float(v) for v in T_world_cam.t],
            'orientation': [float(v) for v in T_world_cam.quat_xyzw]}
