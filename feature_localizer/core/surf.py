"""SURF and upright SURF, implemented on an integral image from the paper.

Bay, Ess, Tuytelaars & Van Gool, "Speeded-Up Robust Features (SURF)", CVIU 110(3), 2008;
section numbers refer to it.

- Fast-Hessian detector (3.1-3.3): box-filter approximations Dxx, Dyy, Dxy of the Gaussian
  second derivatives, normalised by the filter area, ``det(H) = Dxx Dyy - (0.9 Dxy)^2``; filter
  sizes 9, 15, 21, 27 in the first octave, the size step doubling per octave (15, 27, 39, 51;
  27, 51, 75, 99; 51, 99, 147, 195) and the sampling step doubling too; 3×3×3 non-maximum
  suppression over position and scale; the maximum interpolated in x, y and scale by fitting a
  3-D quadratic (Brown & Lowe 2002). The scale of a filter of size L is ``s = 1.2 L / 9``.
- Orientation (4.1): Haar wavelet responses of size 4s at the points of a circle of radius 6s
  (sampling step s), weighted by a Gaussian of σ = 2s; the longest vector of the responses in a
  sliding window of π/3 gives the orientation. Upright SURF (U-SURF) skips this step.
- Descriptor (4.1): a 20s square window aligned with the orientation, 4×4 sub-regions of 5×5
  samples, Haar responses of size 2s weighted by a Gaussian of σ = 3.3s centred at the keypoint,
  ``(Σdx, Σdy, Σ|dx|, Σ|dy|)`` per sub-region: 64 values, unit-normalised. The extended variant
  splits the sums by the sign of dy (for dx terms) and of dx (for dy terms): 128 values.
- The sign of the Laplacian (``Dxx + Dyy``) is kept in the keypoint's ``class_id`` (+1 / -1):
  bright blobs on dark ground and the reverse never match (4.3).

Box filters, non-maximum suppression, Haar wavelets, the orientation window and the descriptor
sums run in compiled loops (`surf_kernels`, numba, cached on disk); the quadratic fit is array
operations here.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core import surf_kernels as kernels

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]

#: Filter-size step of the first octave and first filter size (3.3).
BASE_SIZE, BASE_STEP, LAYERS = 9, 6, 4


def warm_up() -> None:
    """Compile (or load from the on-disk cache) every kernel, so no frame pays for it.

    Creating a SURF algorithm by name calls this; a cold compile takes seconds, a cached load
    milliseconds (README, performance section).
    """
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur((rng.random((96, 96)) * 255).astype(np.uint8), (5, 5), 1.5)
    SURF(n_octaves=1).detectAndCompute(image)


def filter_sizes(octave: int) -> list[int]:
    """Box filter sizes of an octave (0-based): 9, 15, 21, 27; 15, 27, 39, 51; ..."""
    step = BASE_STEP * 2 ** octave
    first = BASE_SIZE if octave == 0 else filter_sizes(octave - 1)[1]
    return [first + step * i for i in range(LAYERS)]


class SURF:
    """SURF detector and descriptor with the OpenCV Feature2D calls the pipeline uses.

    Parameters
    ----------
    hessian_threshold : float
        Smallest determinant of the area-normalised Hessian (image scaled to [0, 1]) kept.
    n_octaves : int
        Octaves of filter sizes (4 in the paper).
    upright : bool
        U-SURF: no orientation assignment (rotation-variant, faster).
    extended : bool
        128-value descriptors instead of 64.
    max_features : int
        Keep the strongest this many keypoints (0: all); only those get an orientation and a
        descriptor.

    """

    def __init__(self, hessian_threshold: float = 0.0001, n_octaves: int = 4,
                 upright: bool = False, extended: bool = False, max_features: int = 0) -> None:
        self.hessian_threshold = hessian_threshold
        self.n_octaves = n_octaves
        self.upright = upright
        self.extended = extended
        self.max_features = max_features

    # The Feature2D interface --------------------------------------------------------------

    def detect(self, image: NDArray[Any], mask: Any = None) -> list[cv2.KeyPoint]:
        """Return the Fast-Hessian keypoints of a grayscale image, strongest first, oriented."""
        return self.detectAndCompute(image)[0]

    def compute(self, image: NDArray[Any], keypoints: list[cv2.KeyPoint],
                descriptors: Any = None) -> tuple[list[cv2.KeyPoint], NDArray[np.float32]]:
        """Describe given keypoints: ``size`` gives the scale, ``angle`` the orientation.

        Upright SURF ignores the angle.
        """
        integral = _Integral(image, margin=self._margin())
        return list(keypoints), self._describe(integral, list(keypoints))

    def detectAndCompute(self, image: NDArray[Any], mask: Any = None
                         ) -> tuple[list[cv2.KeyPoint], NDArray[np.float32]]:
        """Detect, keep the strongest, orient and describe, on one integral image."""
        integral = _Integral(image, margin=self._margin())
        keypoints = self._detect(integral)
        if not self.upright:
            self._assign_orientations(integral, keypoints)
        return keypoints, self._describe(integral, keypoints)

    # Detection (3) ------------------------------------------------------------------------

    def _margin(self) -> int:
        # room for the largest filter; Haar samples beyond it read the (zero) padding
        return filter_sizes(self.n_octaves - 1)[-1] // 2 + 2

    def _detect(self, integral: _Integral) -> list[cv2.KeyPoint]:
        """Keypoints, strongest first, at most `max_features` of them."""
        found: list[F64] = []
        for octave in range(self.n_octaves):
            sizes = np.array(filter_sizes(octave), np.int64)
            step = 2 ** octave
            det, trace = integral.octave_responses(sizes, step)
            layers, ys, xs = kernels.local_maxima(det, self.hessian_threshold)
            if len(ys) == 0:
                continue
            offsets, response = _quadratic_peak(det, layers, ys, xs)
            keep = np.all(np.abs(offsets) < 0.5, axis=1)
            size = sizes[layers] + offsets[:, 2] * float(sizes[1] - sizes[0])
            x = (xs + offsets[:, 0]) * step
            y = (ys + offsets[:, 1]) * step
            half = size / 2  # the filter must lie inside the image
            keep &= ((x >= half) & (x <= integral.width - 1 - half)
                     & (y >= half) & (y <= integral.height - 1 - half))
            sign = np.where(trace[layers, ys, xs] >= 0, 1.0, -1.0)
            found.append(np.stack([x, y, size, response, np.full(len(x), octave), sign])[:, keep])
        if not found:
            return []
        x, y, size, response, octave, sign = np.concatenate(found, axis=1)
        order = np.argsort(-response, kind='stable')
        if self.max_features:
            order = order[:self.max_features]
        return [cv2.KeyPoint(float(x[k]), float(y[k]), float(size[k]), -1.0, float(response[k]),
                             int(octave[k]), int(sign[k])) for k in order]

    # Orientation (4.1) and descriptor (4.1), compiled ---------------------------------------

    def _assign_orientations(self, integral: _Integral, keypoints: list[cv2.KeyPoint]) -> None:
        if not keypoints:
            return
        xy, scale = _positions_and_scales(keypoints)
        angles = kernels.orientations(integral.S, integral.margin, xy[:, 0].copy(),
                                      xy[:, 1].copy(), scale)
        for kp, angle in zip(keypoints, np.degrees(angles), strict=True):
            kp.angle = float(angle) % 360.0

    def _describe(self, integral: _Integral, keypoints: list[cv2.KeyPoint]
                  ) -> NDArray[np.float32]:
        if not keypoints:
            return np.zeros((0, 128 if self.extended else 64), np.float32)
        xy, scale = _positions_and_scales(keypoints)
        if self.upright:
            theta = np.zeros(len(keypoints))
        else:
            theta = np.radians([kp.angle if kp.angle >= 0 else 0.0 for kp in keypoints])
        result: NDArray[np.float32] = kernels.descriptors(
            integral.S, integral.margin, xy[:, 0].copy(), xy[:, 1].copy(), scale,
            np.asarray(theta, np.float64), self.extended)
        return result


class _Integral:
    """Integral image of a zero-padded grayscale image scaled to [0, 1]."""

    def __init__(self, image: NDArray[Any], margin: int) -> None:
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        self.height, self.width = gray.shape
        self.margin = margin
        padded = cv2.copyMakeBorder(np.asarray(gray, np.float64) / 255.0, margin, margin,
                                    margin, margin, cv2.BORDER_CONSTANT, value=0)
        # S[r, c] = sum of padded[:r, :c]
        self.S: F64 = np.asarray(cv2.integral(padded, sdepth=cv2.CV_64F), np.float64)

    def octave_responses(self, sizes: NDArray[np.int64], step: int) -> tuple[F32, F32]:
        """Area-normalised det(H) and trace(H), shape (len(sizes), rows, cols), of an octave."""
        rows = (self.height + step - 1) // step
        cols = (self.width + step - 1) // step
        det: F32
        trace: F32
        det, trace = kernels.octave_responses(self.S, self.margin, sizes, step, rows, cols)
        return det, trace


def _positions_and_scales(keypoints: list[cv2.KeyPoint]) -> tuple[F64, F64]:
    xy = np.array([kp.pt for kp in keypoints], np.float64)
    scale = np.array([1.2 * kp.size / 9.0 for kp in keypoints], np.float64)
    return xy, scale


def _quadratic_peak(det: F32, layers: NDArray[np.int64], ys: NDArray[np.int64],
                    xs: NDArray[np.int64]) -> tuple[F64, F64]:
    """Interpolate each peak: offsets (x, y, scale) and response of the fitted maximum.

    The quadratic through the 3×3×3 neighbourhood (Brown & Lowe 2002).
    """
    d, s = det, layers
    c = d[s, ys, xs]
    gx = (d[s, ys, xs + 1] - d[s, ys, xs - 1]) / 2
    gy = (d[s, ys + 1, xs] - d[s, ys - 1, xs]) / 2
    gs = (d[s + 1, ys, xs] - d[s - 1, ys, xs]) / 2
    hxx = d[s, ys, xs + 1] + d[s, ys, xs - 1] - 2 * c
    hyy = d[s, ys + 1, xs] + d[s, ys - 1, xs] - 2 * c
    hss = d[s + 1, ys, xs] + d[s - 1, ys, xs] - 2 * c
    hxy = (d[s, ys + 1, xs + 1] - d[s, ys + 1, xs - 1]
           - d[s, ys - 1, xs + 1] + d[s, ys - 1, xs - 1]) / 4
    hxs = (d[s + 1, ys, xs + 1] - d[s + 1, ys, xs - 1]
           - d[s - 1, ys, xs + 1] + d[s - 1, ys, xs - 1]) / 4
    hys = (d[s + 1, ys + 1, xs] - d[s + 1, ys - 1, xs]
           - d[s - 1, ys + 1, xs] + d[s - 1, ys - 1, xs]) / 4
    H = np.stack([np.stack([hxx, hxy, hxs], -1), np.stack([hxy, hyy, hys], -1),
                  np.stack([hxs, hys, hss], -1)], -2)
    g = np.stack([gx, gy, gs], -1)
    offsets = np.full_like(g, np.inf)
    solvable = np.abs(np.linalg.det(H)) > 1e-18
    offsets[solvable] = -np.linalg.solve(H[solvable], g[solvable][..., None])[..., 0]
    value = c + 0.5 * np.einsum('ni,ni->n', g, np.where(np.isfinite(offsets), offsets, 0))
    return offsets, value
