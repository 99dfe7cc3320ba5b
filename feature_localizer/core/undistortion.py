"""Undistortion of images and points, with remap tables built once per camera model."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.image_array import ImageArray
from feature_localizer.core.rigid_transform import FloatArray

#: Output intrinsics policies: keep the input camera matrix, or OpenCV's optimal new one.
OUTPUT_POLICIES = ('keep', 'optimal')


class Undistorter:
    """Maps images and pixels of a distorted camera to an undistorted pinhole camera.

    Parameters
    ----------
    camera : CameraModel
        The distorted input camera.
    policy : {'keep', 'optimal'}
        Output camera matrix: the input ``K`` (``'keep'``), or the optimal new matrix for
        ``alpha`` (``'optimal'``; 0 keeps only valid pixels, 1 keeps every input pixel).
    alpha : float
        Free scaling parameter in [0, 1] for the optimal policy.

    Attributes
    ----------
    output : CameraModel
        The undistorted pinhole camera whose images `undistort_image` returns.

    """

    def __init__(self, camera: CameraModel, policy: str = 'keep', alpha: float = 0.0) -> None:
        if policy not in OUTPUT_POLICIES:
            raise ValueError(
                f"unknown output policy '{policy}'; known: {', '.join(OUTPUT_POLICIES)}")
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f'alpha must be in [0, 1], got {alpha}')
        self.input = camera
        self.output = camera.with_intrinsics(self._output_matrix(camera, policy, alpha))
        self._maps: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None

    @staticmethod
    def _output_matrix(camera: CameraModel, policy: str, alpha: float) -> FloatArray:
        if policy == 'keep' or not camera.is_distorted:
            return camera.K.copy()
        if camera.distortion_model == 'equidistant':
            K_new = cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(
                camera.K, camera.distortion_coeffs, camera.size, np.eye(3), balance=alpha)
        else:
            K_new, _ = cv2.getOptimalNewCameraMatrix(
                camera.K, camera.distortion_coeffs, camera.size, alpha, camera.size)
        matrix: FloatArray = np.asarray(K_new, dtype=np.float64)
        return matrix

    def _remap_tables(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        if self._maps is None:
            cam, K_new = self.input, self.output.K
            if cam.distortion_model == 'equidistant':
                map1, map2 = cv2.fisheye.initUndistortRectifyMap(
                    cam.K, cam.distortion_coeffs, np.eye(3), K_new, cam.size, cv2.CV_32FC1)
            else:
                map1, map2 = cv2.initUndistortRectifyMap(
                    cam.K, cam._opencv_coeffs(), np.eye(3), K_new, cam.size, cv2.CV_32FC1)
            self._maps = (np.asarray(map1, np.float32), np.asarray(map2, np.float32))
        return self._maps

    def undistort_image(self, image: ImageArray) -> ImageArray:
        """Undistort an image of the input camera's size (any channel count and dtype).

        Raises
        ------
        ValueError
            If the image size differs from the camera model's.

        """
        height, width = image.shape[:2]
        if (width, height) != self.input.size:
            raise ValueError(f'image is {width}×{height}, the camera model '
                             f"'{self.input.name}' is {self.input.width}×{self.input.height}")
        if not self.input.is_distorted and np.array_equal(self.output.K, self.input.K):
            return image
        map1, map2 = self._remap_tables()
        undistorted: ImageArray = cv2.remap(image, map1, map2, cv2.INTER_LINEAR,
                                       borderMode=cv2.BORDER_CONSTANT)
        return undistorted

    def undistort_points(self, pixels: ArrayLike) -> FloatArray:
        """Pixels of the output camera for distorted pixels of the input one, shape (N, 2)."""
        normalized = self.input.undistort_to_normalized(pixels)
        out: FloatArray = normalized @ self.output.K[:2, :2].T + self.output.K[:2, 2]
        return out
