"""``sensor_msgs/Image`` and ``sensor_msgs/CompressedImage`` to and from numpy arrays.

The functions read and fill plain attributes (``height``, ``width``, ``encoding``,
``is_bigendian``, ``step``, ``data``; ``format`` and ``data`` of a compressed image), so they
serve rclpy messages and the message classes of ``rosbags`` alike. Arrays keep the message's
channel order: an ``rgb8`` image is an RGB array. `to_opencv` gives what OpenCV expects
(grey or BGR), to show or save a frame in its original colours.
"""

from __future__ import annotations

from dataclasses import dataclass
import sys
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from feature_localizer.errors import FeatureLocalizerError


class ImageEncodingError(FeatureLocalizerError):
    """An image message cannot be turned into an array (or an array into a message)."""


@dataclass(frozen=True)
class Encoding:
    """Layout of one ``sensor_msgs/Image`` encoding."""

    dtype: type[np.generic]
    #: Values per stored pixel (a YUV 4:2:2 pixel is two bytes: Y and, alternately, U or V).
    channels: int
    #: The OpenCV conversion from this layout to grey/BGR, or None if none is needed.
    to_opencv: int | None = None
    #: ``pixels`` (one stored pixel per image pixel, in colour channels that can be resampled),
    #: ``mosaic`` (a Bayer colour filter array), ``yuv422`` (packed, width even) or ``yuv420``
    #: (NV12/NV21: a Y plane, then a half-height plane of interleaved chroma; both sides even).
    kind: str = 'pixels'

    @property
    def resamplable(self) -> bool:
        """Whether the stored array is an image that can be warped as it is."""
        return self.kind == 'pixels'


# The names of sensor_msgs/image_encodings.hpp, plus nv12 (the usual 4:2:0 layout of V4L2
# cameras and video decoders, which ROS names only for its chroma-swapped twin nv21). OpenCV
# names a Bayer pattern by its first row (COLOR_BayerRGGB2BGR for bayer_rggb).
ENCODINGS: dict[str, Encoding] = {
    'mono8': Encoding(np.uint8, 1),
    '8UC1': Encoding(np.uint8, 1),
    'mono16': Encoding(np.uint16, 1),
    '16UC1': Encoding(np.uint16, 1),
    'bgr8': Encoding(np.uint8, 3),
    '8UC3': Encoding(np.uint8, 3),
    'rgb8': Encoding(np.uint8, 3, cv2.COLOR_RGB2BGR),
    'bgra8': Encoding(np.uint8, 4, cv2.COLOR_BGRA2BGR),
    'rgba8': Encoding(np.uint8, 4, cv2.COLOR_RGBA2BGR),
    'bgr16': Encoding(np.uint16, 3),
    '16UC3': Encoding(np.uint16, 3),
    'rgb16': Encoding(np.uint16, 3, cv2.COLOR_RGB2BGR),
    'bgra16': Encoding(np.uint16, 4, cv2.COLOR_BGRA2BGR),
    'rgba16': Encoding(np.uint16, 4, cv2.COLOR_RGBA2BGR),
    **{f'bayer_{pattern}{bits}': Encoding(dtype, 1, code, 'mosaic')
       for pattern, code in (('rggb', cv2.COLOR_BayerRGGB2BGR), ('bggr', cv2.COLOR_BayerBGGR2BGR),
                             ('gbrg', cv2.COLOR_BayerGBRG2BGR), ('grbg', cv2.COLOR_BayerGRBG2BGR))
       for bits, dtype in ((8, np.uint8), (16, np.uint16))},
    'uyvy': Encoding(np.uint8, 2, cv2.COLOR_YUV2BGR_UYVY, 'yuv422'),
    'yuv422': Encoding(np.uint8, 2, cv2.COLOR_YUV2BGR_UYVY, 'yuv422'),
    'yuyv': Encoding(np.uint8, 2, cv2.COLOR_YUV2BGR_YUYV, 'yuv422'),
    'yuv422_yuy2': Encoding(np.uint8, 2, cv2.COLOR_YUV2BGR_YUYV, 'yuv422'),
    'nv12': Encoding(np.uint8, 1, cv2.COLOR_YUV2BGR_NV12, 'yuv420'),
    'nv21': Encoding(np.uint8, 1, cv2.COLOR_YUV2BGR_NV21, 'yuv420'),
}

#: The encoding of an OpenCV array (grey or BGR), by dtype and channels, for republishing.
OPENCV_ENCODINGS = {('uint8', 1): 'mono8', ('uint8', 3): 'bgr8', ('uint16', 1): 'mono16',
                    ('uint16', 3): 'bgr16'}

Array = NDArray[Any]


def image_to_array(msg: Any) -> Array:
    """Return the stored pixels of an image message, shape (rows, width[, channels]).

    Rows are ``height`` (``height`` × 3/2 for NV12/NV21: the Y plane, then the chroma plane),
    read ``step`` bytes apart (padding is dropped), multi-byte values in the byte order
    ``is_bigendian`` gives. The result is a copy in native byte order, in the message's layout
    (a Bayer mosaic stays a mosaic): `to_opencv` converts it to grey or BGR.

    Raises
    ------
    ImageEncodingError
        Unknown encoding, no pixels (0 × 0), an odd size where the chroma is subsampled, or
        ``step``/``data`` too short for the rows.

    """
    encoding = _encoding(msg.encoding)
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ImageEncodingError(f'{msg.encoding} image of {width}×{height} pixels: no pixels')
    _check_subsampled_size(msg.encoding, encoding, width, height)
    rows = height * 3 // 2 if encoding.kind == 'yuv420' else height
    itemsize = np.dtype(encoding.dtype).itemsize
    row_bytes = width * encoding.channels * itemsize
    data = _bytes(msg.data)
    if step < row_bytes:
        raise ImageEncodingError(f'{msg.encoding} image: step {step} is shorter than a row '
                                 f'of {width} pixels ({row_bytes} bytes)')
    needed = step * (rows - 1) + row_bytes
    if data.size < needed:
        raise ImageEncodingError(f'{msg.encoding} image: {data.size} bytes of data for '
                                 f'{rows} rows of step {step}')
    strided = np.lib.stride_tricks.as_strided(data, shape=(rows, row_bytes), strides=(step, 1))
    dtype = np.dtype(encoding.dtype).newbyteorder('>' if msg.is_bigendian else '<')
    pixels = strided.copy().view(dtype)
    shape = (rows, width) if encoding.channels == 1 else (rows, width, encoding.channels)
    return pixels.reshape(shape).astype(np.dtype(encoding.dtype).newbyteorder('='))


def array_to_image_fields(array: Array, encoding: str) -> dict[str, Any]:
    """Return the fields of an image message holding ``array``: no padding, native byte order.

    ``array`` is in the encoding's stored layout, as `image_to_array` returns it.

    Raises
    ------
    ImageEncodingError
        Unknown encoding, or an array whose dtype, channel count or size does not fit it.

    """
    layout = _encoding(encoding)
    channels = 1 if array.ndim == 2 else array.shape[2]
    if array.dtype != layout.dtype or channels != layout.channels or array.ndim not in (2, 3):
        raise ImageEncodingError(
            f'{encoding} holds {layout.channels} channel(s) of {np.dtype(layout.dtype).name}, '
            f'got an array of shape {array.shape} and dtype {array.dtype}')
    pixels = np.ascontiguousarray(array)
    rows, width = pixels.shape[:2]
    if layout.kind == 'yuv420' and rows % 3:
        raise ImageEncodingError(f'{encoding} array of {rows} rows: not a Y plane and a chroma '
                                 'plane of half its height')
    height = rows * 2 // 3 if layout.kind == 'yuv420' else rows
    _check_subsampled_size(encoding, layout, width, height)
    return {'height': height, 'width': width, 'encoding': encoding,
            'is_bigendian': int(sys.byteorder == 'big' and pixels.itemsize > 1),
            'step': width * channels * pixels.itemsize,
            'data': pixels.reshape(-1).view(np.uint8)}


def compressed_to_array(msg: Any) -> Array:
    """Decode a ``CompressedImage`` (PNG, JPEG, ...) to a grey or BGR array.

    Raises
    ------
    ImageEncodingError
        The data does not decode.

    """
    data = _bytes(msg.data)
    try:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    except cv2.error:
        image = None
    if image is None or image.size == 0:
        raise ImageEncodingError(f"compressed image of format '{msg.format}' "
                                 f'({data.size} bytes) does not decode')
    return np.asarray(image)


def array_to_compressed_fields(array: Array, image_format: str = 'png') -> dict[str, Any]:
    """Return ``format`` and ``data`` of a ``CompressedImage`` holding a grey or BGR array."""
    ok, encoded = cv2.imencode(f'.{image_format}', array)
    if not ok:
        raise ImageEncodingError(f'OpenCV cannot encode a {array.dtype} array of shape '
                                 f'{array.shape} as {image_format}')
    return {'format': image_format, 'data': encoded.reshape(-1)}


def to_opencv(msg: Any) -> Array:
    """Return an ``Image`` or ``CompressedImage`` message as a grey or BGR array.

    Colour frames become BGR of the message's depth (8 or 16 bit): Bayer mosaics demosaiced
    (bilinear), YUV converted with BT.601 (OpenCV's conversions), alpha dropped.
    """
    if hasattr(msg, 'format') and not hasattr(msg, 'encoding'):
        return compressed_to_array(msg)
    return opencv_pixels(image_to_array(msg), msg.encoding)


def opencv_pixels(array: Array, encoding: str) -> Array:
    """Return pixels stored as ``encoding`` (`image_to_array`'s) as a grey or BGR array.

    As `to_opencv` returns a message of them: a frame undistorted in-process (stored pixels
    that `resamplable_pixels` gave) needs no message made and decoded again.
    """
    conversion = _encoding(encoding).to_opencv
    return array if conversion is None else cv2.cvtColor(array, conversion)


def resamplable_pixels(msg: Any) -> tuple[Array, str]:
    """Return a frame's pixels as an image that can be warped, and the encoding to send it in.

    Frames whose stored pixels are such an image (grey, RGB, BGR, with or without alpha, 8 or
    16 bit) keep their pixels and encoding. Bayer mosaics and YUV frames, whose stored values
    would be mixed up by any interpolation, and compressed frames, become grey or BGR
    (`to_opencv`, alpha dropped) in mono8/bgr8/mono16/bgr16.

    Raises
    ------
    ImageEncodingError
        As `image_to_array`, `compressed_to_array`.

    """
    if hasattr(msg, 'encoding') and _encoding(msg.encoding).resamplable:
        return image_to_array(msg), msg.encoding
    pixels = to_opencv(msg)
    if pixels.ndim == 3 and pixels.shape[2] == 4:
        pixels = pixels[:, :, :3]  # BGRA: the alpha channel carries no scene
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    encoding = OPENCV_ENCODINGS.get((pixels.dtype.name, channels))
    if encoding is None:
        raise ImageEncodingError(f'frame of {pixels.dtype} pixels of shape {pixels.shape}: no '
                                 'raw encoding for it')
    return pixels, encoding


def _encoding(name: str) -> Encoding:
    try:
        return ENCODINGS[name]
    except KeyError:
        raise ImageEncodingError(f"unsupported image encoding '{name}'; supported: "
                                 f"{', '.join(ENCODINGS)}") from None


def _check_subsampled_size(name: str, encoding: Encoding, width: int, height: int) -> None:
    """Refuse an odd width (4:2:2, 4:2:0) or height (4:2:0): the chroma would not tile."""
    if encoding.kind in ('yuv422', 'yuv420') and width % 2:
        raise ImageEncodingError(f'{name} image of odd width {width}: the chroma is shared by '
                                 'pixel pairs')
    if encoding.kind == 'yuv420' and height % 2:
        raise ImageEncodingError(f'{name} image of odd height {height}: the chroma is shared by '
                                 'pixel pairs of two rows')


def _bytes(data: Any) -> NDArray[np.uint8]:
    """View a message's ``data`` (numpy array, bytes, array.array or list of ints) as bytes."""
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    return np.frombuffer(bytes(data), dtype=np.uint8)
