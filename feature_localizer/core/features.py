"""Feature algorithms selected by name: detectors, descriptors and their tunable parameters.

A name is one of `known_algorithms()`: a complete algorithm (``SIFT``, ``ORB``, ``AKAZE``,
``BRISK``, ``KAZE``, and our ``SURF`` and upright ``USURF``), or a pair ``DETECTOR+DESCRIPTOR``
(``ORB+BEBLID``, ``BRISK+FREAK``, ...) that
detects with one and describes with the other, as in the comparison of binary descriptors by
inlier ratio this package's evaluation reproduces. Each algorithm knows its descriptor norm
(Hamming for binary descriptors, L2 for float ones) so matching needs no further setting.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.core.image_array import ImageArray
from feature_localizer.core.rigid_transform import FloatArray

#: The OpenCV objects an algorithm runs: a detector, and a descriptor extractor (maybe the same).
Backend = Any
#: Corrects keypoint positions in place: ``(keypoints, (width, height), parameters)``.
KeypointFix = Callable[[Any, tuple[int, int], Mapping[str, Any]], None]
# OpenCV's type stubs do not list the feature factories (nor the contrib module's).
_cv: Any = cv2
_contrib: Any = cv2.xfeatures2d


@dataclass(frozen=True)
class Param:
    """One tunable parameter of an algorithm: default, type and valid range."""

    default: float | int | bool
    description: str
    minimum: float | None = None
    maximum: float | None = None

    def check(self, name: str, value: Any) -> float | int | bool:
        """Return ``value`` converted to the parameter's type, or raise ValueError saying why."""
        kind = type(self.default)
        if kind is bool:
            if not isinstance(value, bool):
                raise ValueError(f'{name} must be true or false, got {value!r}')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'{name} must be a number, got {value!r}')
        if kind is int and float(value) != int(value):
            raise ValueError(f'{name} must be an integer, got {value!r}')
        converted = kind(value)
        if self.minimum is not None and converted < self.minimum:
            raise ValueError(f'{name} must be ≥ {self.minimum}, got {value}')
        if self.maximum is not None and converted > self.maximum:
            raise ValueError(f'{name} must be ≤ {self.maximum}, got {value}')
        return converted


MAX_FEATURES = Param(2000, 'keep at most this many keypoints, strongest first (0: all)', 0, 100000)


@dataclass(frozen=True)
class AlgorithmSpec:
    """How to build one detector or descriptor from its parameters."""

    params: Mapping[str, Param]
    build: Callable[[Mapping[str, Any]], Backend]
    #: ``cv2.NORM_*`` of its descriptors, or None for a detector only.
    norm: int | None
    #: Sets the budget inside the detector itself (else the strongest keypoints are kept after).
    native_budget: bool = False
    #: Moves the detector's keypoints (in place) to where the features are in the image:
    #: ``(keypoints, (width, height), parameters)`` (`sift_keypoints_in_place`,
    #: `orb_keypoints_in_place`).
    keypoint_fix: KeypointFix | None = None


def _orb(p: Mapping[str, Any]) -> Backend:
    return _cv.ORB_create(p['max_features'] or 100000, p['scale_factor'], p['n_levels'],
                          p['edge_threshold'], 0, p['wta_k'], cv2.ORB_HARRIS_SCORE,
                          p['patch_size'], p['fast_threshold'])


def _orb_norm(p: Mapping[str, Any]) -> int:
    return cv2.NORM_HAMMING if p.get('wta_k', 2) == 2 else cv2.NORM_HAMMING2


#: KAZE and AKAZE (Alcantarilla et al. 2012, 2013) share their detector's parameters.
_NONLINEAR_SCALE_SPACE = {
    'max_features': MAX_FEATURES,
    'threshold': Param(0.001, 'detector response threshold', 0.0),
    'n_octaves': Param(4, 'octaves', 1, 10),
    'n_octave_layers': Param(4, 'sublevels per octave', 1, 10),
}

#: Our SURF (Bay et al. 2008, `feature_localizer.core.surf`) and its upright variant.
_SURF_PARAMS = {
    'max_features': MAX_FEATURES,
    'hessian_threshold': Param(0.0001, 'smallest det(H) of the area-normalised box filters '
                                       '(image in [0, 1])', 0.0),
    'n_octaves': Param(4, 'octaves of filter sizes', 1, 4),
    'extended': Param(False, '128-value descriptors instead of 64'),
}


def _surf(p: Mapping[str, Any], upright: bool) -> Backend:
    # imported here: only SURF users pay for loading numba
    from feature_localizer.core.surf import SURF, warm_up

    warm_up()  # the compile cost lands here, when the algorithm is chosen, not on a frame
    return SURF(p['hessian_threshold'], p['n_octaves'], upright, p['extended'],
                p['max_features'])


#: Keypoint positions as OpenCV's SIFT and ORB report them are off where their image pyramids
#: resample: pixel j of an image resized by bilinear interpolation from width W to w lies at
#: (j + 0.5) · W / w − 0.5 of the original, while the detectors scale j back by W / w alone.
#: SIFT doubles the image first and so reports every keypoint 0.25 px right of and below the
#: feature; ORB's level l (scale factor f) has w = round(W / f^l) and is off by up to ~0.8 px.
#: Measured: keypoints of an image and of the image turned by 180° disagree by twice the
#: offset (SIFT (0.25, 0.25) px, median of 1900; ORB 0.1 to 0.8 px by level), after the
#: corrections below by 0.000, as AKAZE, BRISK and our SURF without any
#: (test_features_and_matching.py). Uncorrected, the offset is a pose bias that no number of
#: matches averages away: with the frame turning against the map, SIFT's hover at 1 m was off
#: by 0.8 mm in a fixed and 0.8 mm in a turning direction.
SIFT_PIXEL_OFFSET = 0.25


def sift_keypoints_in_place(keypoints: Any, size: tuple[int, int],
                            params: Mapping[str, Any]) -> None:
    """Move SIFT's keypoints by −`SIFT_PIXEL_OFFSET` in x and y."""
    for keypoint in keypoints:
        x, y = keypoint.pt
        keypoint.pt = (x - SIFT_PIXEL_OFFSET, y - SIFT_PIXEL_OFFSET)


def orb_keypoints_in_place(keypoints: Any, size: tuple[int, int],
                           params: Mapping[str, Any]) -> None:
    """Move ORB's keypoints of level l from ``x_l · f^l`` to ``(x_l + 0.5) · W / w_l − 0.5``."""
    width, height = size
    factor = params['scale_factor']
    for keypoint in keypoints:
        if keypoint.octave == 0:
            continue
        scale = factor ** keypoint.octave
        x, y = keypoint.pt
        keypoint.pt = ((x / scale + 0.5) * width / round(width / scale) - 0.5,
                       (y / scale + 0.5) * height / round(height / scale) - 0.5)

DETECTORS_AND_DESCRIPTORS: dict[str, AlgorithmSpec] = {
    'SIFT': AlgorithmSpec({
        'max_features': MAX_FEATURES,
        'n_octave_layers': Param(3, 'scales per octave (Lowe 2004: 3)', 1, 10),
        'contrast_threshold': Param(0.04, 'DoG contrast threshold (divided by the layers)', 0.0),
        'edge_threshold': Param(10.0, 'principal curvature ratio limit', 1.0),
        'sigma': Param(1.6, 'Gaussian sigma of the first octave', 0.1),
    }, lambda p: _cv.SIFT_create(p['max_features'], p['n_octave_layers'],
                                 p['contrast_threshold'], p['edge_threshold'], p['sigma']),
        cv2.NORM_L2, native_budget=True, keypoint_fix=sift_keypoints_in_place),
    'ORB': AlgorithmSpec({
        'max_features': MAX_FEATURES,
        'scale_factor': Param(1.2, 'pyramid decimation ratio (Rublee et al. 2011)', 1.01, 2.0),
        'n_levels': Param(8, 'pyramid levels', 1, 20),
        'edge_threshold': Param(31, 'border without features, px', 0, 200),
        'fast_threshold': Param(20, 'FAST intensity threshold', 1, 255),
        'wta_k': Param(2, 'points per BRIEF comparison (2, 3 or 4)', 2, 4),
        'patch_size': Param(31, 'BRIEF patch size, px', 2, 200),
    }, _orb, cv2.NORM_HAMMING, native_budget=True, keypoint_fix=orb_keypoints_in_place),
    'AKAZE': AlgorithmSpec(_NONLINEAR_SCALE_SPACE, lambda p: _contrib.AKAZE_create(
        threshold=p['threshold'], nOctaves=p['n_octaves'], nOctaveLayers=p['n_octave_layers']),
        cv2.NORM_HAMMING),
    'BRISK': AlgorithmSpec({
        'max_features': MAX_FEATURES,
        'threshold': Param(30, 'AGAST detection threshold', 1, 255),
        'n_octaves': Param(3, 'octaves', 0, 8),
        'pattern_scale': Param(1.0, 'scale of the sampling pattern', 0.1, 10.0),
    }, lambda p: _contrib.BRISK_create(p['threshold'], p['n_octaves'], p['pattern_scale']),
        cv2.NORM_HAMMING),
    'KAZE': AlgorithmSpec(_NONLINEAR_SCALE_SPACE, lambda p: _contrib.KAZE_create(
        threshold=p['threshold'], nOctaves=p['n_octaves'], nOctaveLayers=p['n_octave_layers']),
        cv2.NORM_L2),
    'SURF': AlgorithmSpec(_SURF_PARAMS, lambda p: _surf(p, upright=False), cv2.NORM_L2,
                          native_budget=True),
    'USURF': AlgorithmSpec(_SURF_PARAMS, lambda p: _surf(p, upright=True), cv2.NORM_L2,
                           native_budget=True),
    'FAST': AlgorithmSpec({
        'max_features': MAX_FEATURES,
        'threshold': Param(20, 'intensity threshold', 1, 255),
    }, lambda p: _cv.FastFeatureDetector_create(p['threshold']), None),
}

#: Scale of BEBLID/TEBLID's sampling window for each detector's keypoint sizes (OpenCV docs).
BOOSTED_SCALE = {'SIFT': 6.75, 'ORB': 1.0, 'AKAZE': 5.0, 'BRISK': 5.0, 'FAST': 5.0, 'KAZE': 6.25,
                 'SURF': 6.25}

#: Descriptors that only describe: built for the detector whose keypoints they get.
DESCRIPTORS: dict[str, tuple[Callable[[str], Backend], int]] = {
    'BEBLID': (lambda det: _contrib.BEBLID_create(BOOSTED_SCALE[det]), cv2.NORM_HAMMING),
    'TEBLID': (lambda det: _contrib.TEBLID_create(BOOSTED_SCALE[det]), cv2.NORM_HAMMING),
    'LATCH': (lambda det: _contrib.LATCH_create(), cv2.NORM_HAMMING),
    'FREAK': (lambda det: _contrib.FREAK_create(), cv2.NORM_HAMMING),
    'BRIEF': (lambda det: _contrib.BriefDescriptorExtractor_create(), cv2.NORM_HAMMING),
    'DAISY': (lambda det: _contrib.DAISY_create(), cv2.NORM_L2),
}
PAIR_DETECTORS = ('ORB', 'BRISK', 'SIFT', 'AKAZE', 'FAST', 'SURF')
#: Descriptors that ignore the keypoint's orientation as OpenCV builds them (BRIEF's and DAISY's
#: ``use_orientation`` is off), the one that finds its own (FREAK's ``orientationNormalized``),
#: and the detector that gives no orientation (FAST's angle is -1).
UNORIENTED_DESCRIPTORS = ('BRIEF', 'DAISY')
SELF_ORIENTING_DESCRIPTORS = ('FREAK',)
UNORIENTED_DETECTORS = ('FAST',)
#: Complete algorithms, each its own detector and descriptor.
COMPLETE = tuple(name for name, spec in DETECTORS_AND_DESCRIPTORS.items() if spec.norm is not None)


def known_algorithms() -> list[str]:
    """Every algorithm name `create_feature_algorithm` accepts."""
    pairs = [f'{det}+{desc}' for det in PAIR_DETECTORS for desc in DESCRIPTORS]
    return [*COMPLETE, *pairs]


def algorithm_parameters(name: str) -> dict[str, Param]:
    """Return the tunable parameters of algorithm ``name`` (a pair takes its detector's)."""
    detector, _ = _split(name)
    return dict(DETECTORS_AND_DESCRIPTORS[detector].params)


@dataclass(frozen=True)
class Features:
    """Keypoints of an image and their descriptors, row ``i`` describing keypoint ``i``.

    Attributes
    ----------
    keypoints : tuple of cv2.KeyPoint
        Positions in pixels (x, y), size, angle (degrees), response, octave.
    descriptors : ndarray, shape (N, D)
        uint8 for binary descriptors (D bytes), float32 for float ones.

    """

    keypoints: tuple[cv2.KeyPoint, ...]
    descriptors: NDArray[np.uint8] | NDArray[np.float32]

    def __len__(self) -> int:
        """Return the number of keypoints."""
        return len(self.keypoints)

    @property
    def points_xy(self) -> FloatArray:
        """Keypoint positions, shape (N, 2), float64, (x, y) pixels."""
        if not self.keypoints:
            return np.zeros((0, 2))
        return np.asarray(cv2.KeyPoint.convert(self.keypoints), np.float64).reshape(-1, 2)


#: Images narrower or lower than this have no features (no detector finds a corner in fewer
#: pixels, and ORB and BRISK fail on them instead of returning none).
MIN_IMAGE_SIDE = 8


@dataclass
class FeatureAlgorithm:
    """A named, configured detector + descriptor; `detect_and_compute` runs it on an image."""

    name: str
    params: dict[str, Any]
    norm: int
    _detector: Backend = field(repr=False)
    _descriptor: Backend = field(repr=False)
    _budget_after_detect: bool = field(repr=False)
    _keypoint_fix: KeypointFix | None = field(default=None, repr=False)

    @property
    def binary(self) -> bool:
        """Whether descriptors are bit strings compared by Hamming distance."""
        return self.norm in (cv2.NORM_HAMMING, cv2.NORM_HAMMING2)

    @property
    def rotation_invariant(self) -> bool:
        """Whether a turned image gives the same descriptors (`is_rotation_invariant`)."""
        return is_rotation_invariant(self.name)

    def detect_and_compute(self, image: ImageArray) -> Features:
        """Detect keypoints and describe them.

        Parameters
        ----------
        image : ndarray, shape (H, W) or (H, W, 3)
            Grayscale or BGR, uint8 (other integer or float images are scaled to uint8).

        Returns
        -------
        Features
            Possibly empty (a frame without texture is not an error).

        """
        gray = to_gray_uint8(image)
        if min(gray.shape[:2]) < MIN_IMAGE_SIDE:  # OpenCV's pyramids fail on such slivers
            return self._no_features()
        if self._detector is self._descriptor and not self._budget_after_detect:
            keypoints, descriptors = self._detector.detectAndCompute(gray, None)
            self._fix(keypoints, gray)
        else:
            keypoints = self._detector.detect(gray, None)
            budget = self.params['max_features']
            if budget and len(keypoints) > budget:
                keypoints = sorted(keypoints, key=lambda kp: -kp.response)[:budget]
            self._fix(keypoints, gray)  # described where the feature is
            keypoints, descriptors = self._descriptor.compute(gray, keypoints)
        if descriptors is None or len(keypoints) == 0:
            return self._no_features()
        return Features(tuple(keypoints), np.asarray(descriptors))

    def _fix(self, keypoints: Any, gray: NDArray[np.uint8]) -> None:
        if self._keypoint_fix is not None:
            self._keypoint_fix(keypoints, (gray.shape[1], gray.shape[0]), self.params)

    def _no_features(self) -> Features:
        empty = np.zeros((0, 32), np.uint8) if self.binary else np.zeros((0, 128), np.float32)
        return Features((), empty)


def create_feature_algorithm(name: str, **params: Any) -> FeatureAlgorithm:
    """Build the algorithm ``name`` with ``params`` overriding its defaults.

    Raises
    ------
    ValueError
        For an unknown name (the message lists the known ones), an unknown parameter (listing
        the algorithm's parameters) or a value out of range.

    """
    detector_name, descriptor_name = _split(name)
    spec = DETECTORS_AND_DESCRIPTORS[detector_name]
    unknown = sorted(set(params) - set(spec.params))
    if unknown:
        raise ValueError(f"{name} has no parameter {', '.join(unknown)}; its parameters: "
                         f"{', '.join(spec.params)}")
    values = {key: param.check(key, params.get(key, param.default))
              for key, param in spec.params.items()}
    detector = spec.build(values)
    if descriptor_name is None:
        assert spec.norm is not None
        norm = _orb_norm(values) if detector_name == 'ORB' else spec.norm
        return FeatureAlgorithm(name, values, norm, detector, detector,
                                not spec.native_budget and bool(values['max_features']),
                                spec.keypoint_fix)
    make_descriptor, norm = DESCRIPTORS[descriptor_name]
    return FeatureAlgorithm(name, values, norm, detector, make_descriptor(detector_name), True,
                            spec.keypoint_fix)


def is_rotation_invariant(name: str) -> bool:
    """Whether algorithm ``name`` describes a feature the same however the image is turned.

    Upright SURF does not (by design), nor a pair whose descriptor ignores orientation or
    whose detector gives none (unless the descriptor finds its own).
    """
    detector, descriptor = _split(name)
    if descriptor is None:
        return detector != 'USURF'
    if descriptor in SELF_ORIENTING_DESCRIPTORS:
        return True
    return descriptor not in UNORIENTED_DESCRIPTORS and detector not in UNORIENTED_DETECTORS


def _split(name: str) -> tuple[str, str | None]:
    if name in COMPLETE:
        return name, None
    detector, plus, descriptor = name.partition('+')
    if plus and detector in PAIR_DETECTORS and descriptor in DESCRIPTORS:
        return detector, descriptor
    raise ValueError(f"unknown feature algorithm '{name}'; known: {', '.join(known_algorithms())}")


def to_gray_uint8(image: ImageArray) -> NDArray[np.uint8]:
    """Grayscale uint8 view of an image (BGR or BGRA colour; other depths as `to_uint8`)."""
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    return to_uint8(image)


#: Share of the darkest and of the brightest pixels that `to_uint8` saturates.
STRETCH_CLIP = 0.001


def to_uint8(image: ImageArray) -> NDArray[np.uint8]:
    """Bring an image of any depth to 8 bits, channels unchanged.

    uint8 is returned as it is. Deeper integer images (mono16, 12-bit sensors in 16-bit words,
    16-bit orthophotos) are stretched linearly from their 0.1th to their 99.9th percentile onto
    0-255, as a camera driver's automatic gain does: a plain cast would wrap around, and a
    shift by 8 bits would leave a 12-bit image nearly black. Float images in [0, 1] are scaled
    by 255, other floats clipped to 0-255.
    """
    if image.dtype == np.uint8:
        return np.asarray(image, dtype=np.uint8)
    if np.issubdtype(image.dtype, np.integer):
        values = np.asarray(image)
        low, high = (float(v) for v in np.quantile(
            values.reshape(-1)[::max(1, values.size // 250_000)],
            [STRETCH_CLIP, 1.0 - STRETCH_CLIP]))
        if high <= low:  # a flat image: keep its level on the type's full range
            top = float(np.iinfo(values.dtype.name).max)
            return np.full(values.shape, round(255 * max(high, 0.0) / top), np.uint8)
        scaled = (values.astype(np.float32) - low) * (255.0 / (high - low))
        return np.asarray(np.clip(scaled, 0, 255), dtype=np.uint8)
    scaled = np.clip(image.astype(np.float64) * (255.0 if image.max() <= 1.0 else 1.0), 0, 255)
    return scaled.astype(np.uint8)
