"""Pinhole camera models with radial-tangential or equidistant distortion.

Pixel coordinates are (x, y) = (column, row). Distortion coefficients follow OpenCV's order:
``radtan`` is ``[k1, k2, p1, p2]`` optionally followed by ``k3`` (ROS ``plumb_bob``) or by
``k3, k4, k5, k6`` (ROS ``rational_polynomial``); ``equidistant`` is ``[k1, k2, k3, k4]`` (Kannala
& Brandt 2006, OpenCV's fisheye module, Kalibr's ``equidistant``); ``none`` has none.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numpy.typing import ArrayLike

from feature_localizer.core.rigid_transform import FloatArray

#: Accepted numbers of coefficients per distortion model.
COEFFICIENT_COUNTS: dict[str, tuple[int, ...]] = {
    'none': (0,),
    'radtan': (4, 5, 8),
    'equidistant': (4,),
}


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics, distortion and image size of one camera.

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    K : ndarray, shape (3, 3), float64
        Camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (a skew entry is kept if given).
    distortion_model : str
        ``'none'``, ``'radtan'`` or ``'equidistant'``.
    distortion_coeffs : ndarray, shape (n,), float64
        See the module docstring for the order.
    name : str
        Camera name (Kalibr's ``camN`` key or ROS ``camera_name``).

    """

    width: int
    height: int
    K: FloatArray
    distortion_model: str = 'none'
    distortion_coeffs: FloatArray = field(default_factory=lambda: np.zeros(0))
    name: str = ''

    def __post_init__(self) -> None:
        """Check the invariants every constructor relies on."""
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f'image size must be positive, got {self.width}×{self.height}')
        if self.K.shape != (3, 3) or not np.all(np.isfinite(self.K)):
            raise ValueError(f'the camera matrix must be 3×3 and finite, got {self.K.tolist()}')
        if self.K[0, 0] <= 0 or self.K[1, 1] <= 0:
            raise ValueError('focal lengths must be positive')
        if not np.all(np.isfinite(self.distortion_coeffs)):
            raise ValueError('distortion coefficients must be finite, got '
                             f'{self.distortion_coeffs.tolist()}')
        counts = COEFFICIENT_COUNTS.get(self.distortion_model)
        if counts is None:
            raise ValueError(f"unknown distortion model '{self.distortion_model}'; known: "
                             f"{', '.join(COEFFICIENT_COUNTS)}")
        if len(self.distortion_coeffs) not in counts:
            raise ValueError(f"'{self.distortion_model}' takes {' or '.join(map(str, counts))} "
                             f'coefficients, got {len(self.distortion_coeffs)}')

    @classmethod
    def pinhole(
        cls, width: int, height: int, fx: float, fy: float, cx: float, cy: float,
        distortion_model: str = 'none', distortion_coeffs: ArrayLike = (), name: str = '',
    ) -> CameraModel:
        """Make a model from focal lengths and principal point in pixels."""
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        return cls(int(width), int(height), K, distortion_model,
                   np.asarray(distortion_coeffs, dtype=np.float64).reshape(-1), name)

    @property
    def size(self) -> tuple[int, int]:
        """Image size ``(width, height)``, the order OpenCV takes."""
        return self.width, self.height

    @property
    def mean_focal_px(self) -> float:
        """Mean of the focal lengths fx and fy, pixels."""
        return mean_focal_length(self.K)

    @property
    def is_distorted(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return bool(np.any(self.distortion_coeffs != 0.0))

    def same_as(self, other: CameraModel) -> bool:
        """Whether both describe the same camera: size, K and distortion (not the name)."""
        return (self.size == other.size and self.distortion_model == other.distortion_model
                and np.array_equal(self.K, other.K)
                and np.array_equal(self.distortion_coeffs, other.distortion_coeffs))

    def with_intrinsics(self, K: FloatArray) -> CameraModel:
        """Return the distortion-free pinhole model with matrix ``K``, same size and name."""
        return replace(self, K=np.array(K, dtype=np.float64), distortion_model='none',
                       distortion_coeffs=np.zeros(0))

    def project(self, points_cam: ArrayLike) -> FloatArray:
        """Project points of the camera frame to (distorted) pixels.

        Parameters
        ----------
        points_cam : array_like, shape (N, 3)
            Points in the camera's optical frame (z forward); they must have z > 0.

        Returns
        -------
        ndarray, shape (N, 2), float64
            Pixel coordinates (x, y).

        """
        pts = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        return self.distort_normalized(pts[:, :2] / pts[:, 2:3])

    def distort_normalized(self, xy: ArrayLike) -> FloatArray:
        """Return the pixels of normalized coordinates ``(X/Z, Y/Z)``, shape (N, 2) in and out."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return self._distort(xy) @ self.K[:2, :2].T + self.K[:2, 2]

    def _distort(self, xy: FloatArray) -> FloatArray:
        d = self.distortion_coeffs
        if self.distortion_model == 'radtan':
            k = np.zeros(8)
            k[:len(d)] = d
            k1, k2, p1, p2, k3, k4, k5, k6 = k
            x, y = xy[:, 0], xy[:, 1]
            r2 = x * x + y * y
            radial = ((1 + r2 * (k1 + r2 * (k2 + r2 * k3)))
                      / (1 + r2 * (k4 + r2 * (k5 + r2 * k6))))
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            return np.stack([xd, yd], axis=1)
        if self.distortion_model == 'equidistant':
            r = np.linalg.norm(xy, axis=1)
            theta = np.arctan(r)
            t2 = theta * theta
            theta_d = theta * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3]))))
            scale: FloatArray = np.divide(theta_d, r, out=np.ones_like(r), where=r > 1e-12)
            return xy * scale[:, None]
        return xy

    def undistort_to_normalized(self, pixels: ArrayLike) -> FloatArray:
        """Return normalized coordinates ``(X/Z, Y/Z)`` of distorted pixels, shape (N, 2)."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        if self.distortion_model == 'equidistant':
            out = cv2.fisheye.undistortPoints(pts, self.K, self.distortion_coeffs)
        else:
            criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
            out = cv2.undistortPoints(pts, self.K, self._opencv_coeffs(), criteria=criteria)
        normalized: FloatArray = out.reshape(-1, 2).astype(np.float64)
        return normalized

    def _opencv_coeffs(self) -> FloatArray:
        return self.distortion_coeffs if len(self.distortion_coeffs) else np.zeros(4)


def mean_focal_length(K: FloatArray) -> float:
    """Mean of the focal lengths fx and fy of the intrinsic matrix ``K``, pixels.

    Written out: `numpy.mean` of the two took ten times as long, a few times a tracked frame.
    """
    return 0.5 * (float(K[0, 0]) + float(K[1, 1]))
