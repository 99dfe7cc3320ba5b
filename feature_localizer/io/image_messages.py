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
    channels: int
    #: The OpenCV conversion from this channel order to grey/BGR, or None if none is needed.
    to_opencv: int | None = None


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
}

Array = NDArray[Any]


def image_to_array(msg: Any) -> Array:
    """Return the pixels of an image message, shape (height, width[, channels]).

    Rows are read ``step`` bytes apart (padding is dropped) and multi-byte pixels in the byte
    order ``is_bigendian`` gives. The result is a copy in native byte order.

    Raises
    ------
    ImageEncodingError
        Unknown encoding, no pixels (0 × 0), or ``step``/``data`` too short for ``height`` ×
        ``width``.

    """
    encoding = _encoding(msg.encoding)
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ImageEncodingError(f'{msg.encoding} image of {width}×{height} pixels: no pixels')
    itemsize = np.dtype(encoding.dtype).itemsize
    row_bytes = width * encoding.channels * itemsize
    data = _bytes(msg.data)
    if step < row_bytes:
        raise ImageEncodingError(f'{msg.encoding} image: step {step} is shorter than a row '
                                 f'of {width} pixels ({row_bytes} bytes)')
    needed = step * (height - 1) + row_bytes if height else 0
    if data.size < needed:
        raise ImageEncodingError(f'{msg.encoding} image: {data.size} bytes of data for '
                                 f'{height} rows of step {step}')
    rows = np.lib.stride_tricks.as_strided(data, shape=(height, row_bytes), strides=(step, 1))
    dtype = np.dtype(encoding.dtype).newbyteorder('>' if msg.is_bigendian else '<')
    pixels = rows.reshape(height, row_bytes).copy().view(dtype)
    shape = (height, width) if encoding.channels == 1 else (height, width, encoding.channels)
    return pixels.reshape(shape).astype(np.dtype(encoding.dtype).newbyteorder('='))


def array_to_image_fields(array: Array, encoding: str) -> dict[str, Any]:
    """Return the fields of an image message holding ``array``: no padding, native byte order.

    Raises
    ------
    ImageEncodingError
        Unknown encoding, or an array whose dtype or channel count does not fit it.

    """
    layout = _encoding(encoding)
    channels = 1 if array.ndim == 2 else array.shape[2]
    if array.dtype != layout.dtype or channels != layout.channels or array.ndim not in (2, 3):
        raise ImageEncodingError(
            f'{encoding} holds {layout.channels} channel(s) of {np.dtype(layout.dtype).name}, '
            f'got an array of shape {array.shape} and dtype {array.dtype}')
    pixels = np.ascontiguousarray(array)
    height, width = pixels.shape[:2]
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
    """Return an ``Image`` or ``CompressedImage`` message as a grey or BGR array."""
    if hasattr(msg, 'format') and not hasattr(msg, 'encoding'):
        return compressed_to_array(msg)
    array = image_to_array(msg)
    conversion = _encoding(msg.encoding).to_opencv
    return array if conversion is None else cv2.cvtColor(array, conversion)


def _encoding(name: str) -> Encoding:
    try:
        return ENCODINGS[name]
    except KeyError:
        raise ImageEncodingError(f"unsupported image encoding '{name}'; supported: "
                                 f"{', '.join(ENCODINGS)}") from None


def _bytes(data: Any) -> NDArray[np.uint8]:
    """View a message's ``data`` (numpy array, bytes, array.array or list of ints) as bytes."""
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    return np.frombuffer(bytes(data), dtype=np.uint8)
