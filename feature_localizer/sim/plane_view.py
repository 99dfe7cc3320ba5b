"""Views of a textured ground plane (z = 0) by an undistorted pinhole camera.

For a pinhole camera a view of a plane is an exact homography of the plane's texture, so a
perspective warp renders it. The texture is sampled from the pyramid level whose resolution
matches the view, and rendered at twice the output size then averaged down, so fine texture
does not alias.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.rigid_transform import FloatArray, RigidTransform

SUPERSAMPLING = 2


def plane_to_image(K: FloatArray, T_world_cam: RigidTransform) -> FloatArray:
    """Homography from ground-plane coordinates ``(X, Y, 1)`` (metres, z = 0) to pixels."""
    T_cam_world = T_world_cam.inverse()
    columns = np.column_stack([T_cam_world.R[:, 0], T_cam_world.R[:, 1], T_cam_world.t])
    H: FloatArray = K @ columns
    return H


@dataclass(frozen=True)
class GroundTexture:
    """An orthophoto lying on the ground plane, north up.

    Attributes
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
        The orthophoto.
    gsd : float
        Metres per pixel.
    centre_xy : tuple of float
        World (X, Y) of the image centre, metres. Image x grows with world X, image y against
        world Y.

    """

    image: NDArray[np.uint8]
    gsd: float
    centre_xy: tuple[float, float] = (0.0, 0.0)

    def plane_to_texture(self) -> FloatArray:
        """Homography from ground-plane coordinates to texture pixels."""
        h, w = self.image.shape[:2]
        s = 1.0 / self.gsd
        return np.array([[s, 0.0, (w - 1) / 2 - s * self.centre_xy[0]],
                         [0.0, -s, (h - 1) / 2 + s * self.centre_xy[1]],
                         [0.0, 0.0, 1.0]])


def render_view(texture: GroundTexture, camera: CameraModel,
                T_world_cam: RigidTransform) -> NDArray[np.uint8]:
    """Render what ``camera`` at pose ``T_world_cam`` sees of the textured plane.

    Pixels that see beyond the texture (or the sky) are black.

    Returns
    -------
    ndarray, shape (camera.height, camera.width[, 3]), uint8

    """
    if camera.is_distorted:
        raise ValueError('render_view renders undistorted pinhole views only')
    s = SUPERSAMPLING
    K_fine = camera.K.copy()
    K_fine[:2] *= s
    K_fine[:2, 2] += (s - 1) / 2.0
    image_to_texture = texture.plane_to_texture() @ np.linalg.inv(
        plane_to_image(K_fine, T_world_cam))
    level = _pyramid_level(image_to_texture, camera.width * s, camera.height * s)
    source = texture.image
    for _ in range(level):
        source = cv2.pyrDown(source)
    # pyrDown keeps every second sample: pixel i of a level is pixel 2i of the one below
    to_level = np.diag([0.5 ** level, 0.5 ** level, 1.0])
    fine = cv2.warpPerspective(source, to_level @ image_to_texture,
                               (camera.width * s, camera.height * s),
                               flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_CONSTANT)
    view: NDArray[np.uint8] = cv2.resize(fine, camera.size, interpolation=cv2.INTER_AREA)
    return view


def _pyramid_level(image_to_texture: FloatArray, width: int, height: int) -> int:
    """Coarsest level at which one output pixel still covers at least one texture pixel."""
    centre = np.array([(width - 1) / 2, (height - 1) / 2, 1.0])
    jacobian = []
    for step in (np.array([1.0, 0, 0]), np.array([0, 1.0, 0])):
        a, b = image_to_texture @ centre, image_to_texture @ (centre + step)
        jacobian.append(np.linalg.norm(b[:2] / b[2] - a[:2] / a[2]))
    texels_per_pixel = float(min(jacobian))
    return max(0, int(np.floor(np.log2(max(texels_per_pixel, 1.0)))))
