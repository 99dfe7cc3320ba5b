"""A textured ground plane (z = 0) and the geometry of its views.

A view renders the texture from the pyramid level whose resolution matches it, at twice the
output size then averaged down, so fine texture does not alias (`camera_renderer`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.rigid_transform import FloatArray

SUPERSAMPLING = 2
#: What lies beyond a texture's image, as OpenCV border modes.
BORDERS = {'black': 0, 'mirror': 4}  # cv2.BORDER_CONSTANT, cv2.BORDER_REFLECT_101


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
    #: Beyond the image: ``black``, or ``mirror`` (the image reflected at its edges).
    border: str = 'black'

    def __post_init__(self) -> None:
        """Refuse an unknown border."""
        if self.border not in BORDERS:
            raise ValueError(f"texture border must be one of {', '.join(BORDERS)}, got "
                             f"'{self.border}'")

    def plane_to_texture(self) -> FloatArray:
        """Homography from ground-plane coordinates to texture pixels."""
        h, w = self.image.shape[:2]
        s = 1.0 / self.gsd
        return np.array([[s, 0.0, (w - 1) / 2 - s * self.centre_xy[0]],
                         [0.0, -s, (h - 1) / 2 + s * self.centre_xy[1]],
                         [0.0, 0.0, 1.0]])


def pyramid_level(image_to_texture: FloatArray, width: int, height: int) -> int:
    """Coarsest level at which one output pixel still covers at least one texture pixel."""
    centre = np.array([(width - 1) / 2, (height - 1) / 2, 1.0])
    jacobian = []
    for step in (np.array([1.0, 0, 0]), np.array([0, 1.0, 0])):
        a, b = image_to_texture @ centre, image_to_texture @ (centre + step)
        jacobian.append(np.linalg.norm(b[:2] / b[2] - a[:2] / a[2]))
    texels_per_pixel = float(min(jacobian))
    return max(0, int(np.floor(np.log2(max(texels_per_pixel, 1.0)))))
