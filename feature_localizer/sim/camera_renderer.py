"""Views of a textured ground plane through a calibrated camera, lens distortion included.

Each output pixel is rendered at ``SUPERSAMPLING``² sample points. The normalized ray of every
sample point is found once per camera by undistorting its pixel position with the camera model
(`CameraModel.undistort_to_normalized`, the exact inverse of the model's projection), so a
frame costs one homography of the rays onto the texture, a bilinear lookup in the pyramid level
whose texel size matches the view, and an area average down to the output size.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.sim.plane_view import BORDERS, GroundTexture, pyramid_level, SUPERSAMPLING

UP = np.array([0.0, 0.0, 1.0])


class CameraRenderer:
    """Renders what one camera sees of one ground texture, from any pose above it."""

    def __init__(self, texture: GroundTexture, camera: CameraModel,
                 supersampling: int = SUPERSAMPLING) -> None:
        self.texture = texture
        self.camera = camera
        self.supersampling = supersampling
        s = supersampling
        columns, rows = np.meshgrid(
            (np.arange(camera.width * s) + 0.5) / s - 0.5,
            (np.arange(camera.height * s) + 0.5) / s - 0.5)
        pixels = np.column_stack([columns.ravel(), rows.ravel()])
        if camera.is_distorted:
            normalized = camera.undistort_to_normalized(pixels)
        else:
            normalized = cv2.perspectiveTransform(pixels[None], np.linalg.inv(camera.K))[0]
        #: Normalized ray ``(X/Z, Y/Z)`` of every sample point, shape (H·s, W·s, 2), float32.
        self.rays = normalized.reshape(camera.height * s, camera.width * s, 2).astype(np.float32)
        border = np.concatenate([self.rays[0], self.rays[-1], self.rays[:, 0], self.rays[:, -1]])
        #: Ray directions (camera frame) along the image border: they must all hit the ground.
        self._border_directions = np.column_stack([border, np.ones(len(border))])
        self._pyramid: list[NDArray[np.uint8]] = [texture.image]

    def render(self, T_world_cam: RigidTransform) -> NDArray[np.uint8]:
        """Return the view from ``T_world_cam``: the camera's size, the texture's channels.

        Ground outside the texture is black, or the texture mirrored (`GroundTexture.border`).

        Raises
        ------
        ValueError
            If the camera is not above the ground or part of its view is above the horizon.

        """
        self._check_sees_only_ground(T_world_cam)
        T_cam_world = T_world_cam.inverse()
        ray_to_plane = np.linalg.inv(np.column_stack(
            [T_cam_world.R[:, 0], T_cam_world.R[:, 1], T_cam_world.t]))
        ray_to_texture = self.texture.plane_to_texture() @ ray_to_plane
        level = self._level(ray_to_texture)
        to_level = np.diag([0.5 ** level, 0.5 ** level, 1.0]) @ ray_to_texture
        lookup = cv2.perspectiveTransform(self.rays, to_level)
        fine = cv2.remap(self._pyramid[level], lookup, None, cv2.INTER_LINEAR,
                         borderMode=BORDERS[self.texture.border])
        return np.asarray(cv2.resize(fine, self.camera.size, interpolation=cv2.INTER_AREA),
                          np.uint8)

    def _level(self, ray_to_texture: NDArray[np.float64]) -> int:
        """Pyramid level for the view's centre; builds the levels on first use."""
        s = self.supersampling
        K_fine = self.camera.K.copy()
        K_fine[:2] *= s
        level = pyramid_level(ray_to_texture @ np.linalg.inv(K_fine),
                              self.camera.width * s, self.camera.height * s)
        while len(self._pyramid) <= level:
            self._pyramid.append(np.asarray(cv2.pyrDown(self._pyramid[-1]), np.uint8))
        return level

    def _check_sees_only_ground(self, T_world_cam: RigidTransform) -> None:
        if T_world_cam.t[2] <= 0:
            raise ValueError(f'camera at height {T_world_cam.t[2]:.3f} m is not above the ground')
        if np.any(self._border_directions @ (T_world_cam.R.T @ UP) >= 0):
            raise ValueError('part of the view is above the horizon; only views of the ground '
                             'can be rendered')


def render_view(texture: GroundTexture, camera: CameraModel,
                T_world_cam: RigidTransform) -> NDArray[np.uint8]:
    """Render one view; for many views by one camera keep a `CameraRenderer` instead."""
    return CameraRenderer(texture, camera).render(T_world_cam)
