"""Every common camera encoding decodes frame-exact, with padded rows, as OpenCV converts it.

Frames are built from a known colour image the way each sensor lays it out (a Bayer mosaic
sampled through its colour filter pattern, YUV from OpenCV's encoders and planes put together
by hand), sent with rows padded beyond the pixels (``step`` > row bytes), and decoded by
`to_opencv`. Each is compared with OpenCV's conversion of the same stored pixels named
independently of our table (the Bayer codes as cv_bridge names them), and with the colours
it was made from, so a swapped pattern or chroma order fails even where OpenCV agrees.
"""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from feature_localizer.io.image_messages import (
    array_to_image_fields,
    ImageEncodingError,
    resamplable_pixels,
    to_opencv,
)

HEIGHT, WIDTH = 48, 64
#: OpenCV's Bayer code per ROS pattern, as cv_bridge names them (by the second row's colours).
CV_BRIDGE_BAYER = {'rggb': cv2.COLOR_BayerBG2BGR, 'bggr': cv2.COLOR_BayerRG2BGR,
                   'gbrg': cv2.COLOR_BayerGR2BGR, 'grbg': cv2.COLOR_BayerGB2BGR}
#: BGR channel index of each colour letter.
CHANNEL = {'b': 0, 'g': 1, 'r': 2}


def colour_blocks(dtype=np.uint8) -> np.ndarray:
    """A BGR image of four flat colour blocks (exact under bilinear demosaicing inside)."""
    top = 255 if dtype == np.uint8 else 65535
    colours = np.array([[0.9, 0.2, 0.1], [0.1, 0.8, 0.3], [0.3, 0.1, 0.7], [0.6, 0.6, 0.6]])
    image = np.zeros((HEIGHT, WIDTH, 3), dtype)
    for k, colour in enumerate(colours):
        rows = slice(0, HEIGHT // 2) if k < 2 else slice(HEIGHT // 2, HEIGHT)
        cols = slice(0, WIDTH // 2) if k % 2 == 0 else slice(WIDTH // 2, WIDTH)
        image[rows, cols] = np.round(colour * top).astype(dtype)
    return image


def smooth_colours() -> np.ndarray:
    """A BGR image of slow colour gradients (so chroma subsampling loses almost nothing)."""
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    return np.dstack([40 + 2 * x, 60 + 3 * y, 200 - x - y]).clip(0, 255).astype(np.uint8)


def mosaic(bgr: np.ndarray, pattern: str) -> np.ndarray:
    """Sample a BGR image through a 2×2 colour filter pattern ('rggb': R at row 0, column 0)."""
    raw = np.zeros(bgr.shape[:2], bgr.dtype)
    for k, letter in enumerate(pattern):
        dy, dx = divmod(k, 2)
        raw[dy::2, dx::2] = bgr[dy::2, dx::2, CHANNEL[letter]]
    return raw


def message(stored: np.ndarray, encoding: str, padding: int = 6, bigendian: bool = False):
    """An Image message of the stored pixels, each row padded with ``padding`` bytes."""
    fields = array_to_image_fields(stored, encoding)
    rows = fields['data'].reshape(-1, fields['step'])
    if bigendian:
        itemsize = stored.dtype.itemsize
        rows = rows.reshape(rows.shape[0], -1, itemsize)[:, :, ::-1].reshape(rows.shape[0], -1)
    padded = np.concatenate([rows, np.full((rows.shape[0], padding), 0xAB, np.uint8)], axis=1)
    return SimpleNamespace(height=fields['height'], width=fields['width'], encoding=encoding,
                           is_bigendian=int(bigendian), step=fields['step'] + padding,
                           data=padded.reshape(-1).tobytes())


@pytest.mark.parametrize('bits', [8, 16])
@pytest.mark.parametrize('pattern', ['rggb', 'bggr', 'gbrg', 'grbg'])
def test_bayer_frames_demosaic_to_the_colours_they_were_sampled_from(pattern, bits):
    dtype = np.uint8 if bits == 8 else np.uint16
    truth = colour_blocks(dtype)
    raw = mosaic(truth, pattern)
    decoded = to_opencv(message(raw, f'bayer_{pattern}{bits}'))
    assert decoded.dtype == dtype and decoded.shape == (HEIGHT, WIDTH, 3)
    assert np.array_equal(decoded, cv2.cvtColor(raw, CV_BRIDGE_BAYER[pattern]))
    # inside each flat block (2 px from its edges) bilinear demosaicing is exact
    for rows in (slice(2, HEIGHT // 2 - 2), slice(HEIGHT // 2 + 2, HEIGHT - 2)):
        for cols in (slice(2, WIDTH // 2 - 2), slice(WIDTH // 2 + 2, WIDTH - 2)):
            assert np.array_equal(decoded[rows, cols], truth[rows, cols]), (rows, cols)


@pytest.mark.parametrize('encoding, to_yuv, from_yuv', [
    ('uyvy', cv2.COLOR_BGR2YUV_UYVY, cv2.COLOR_YUV2BGR_UYVY),
    ('yuv422', cv2.COLOR_BGR2YUV_UYVY, cv2.COLOR_YUV2BGR_UYVY),
    ('yuyv', cv2.COLOR_BGR2YUV_YUYV, cv2.COLOR_YUV2BGR_YUYV),
    ('yuv422_yuy2', cv2.COLOR_BGR2YUV_YUYV, cv2.COLOR_YUV2BGR_YUYV),
])
def test_yuv422_frames_decode_as_opencv_and_to_their_colours(encoding, to_yuv, from_yuv):
    truth = smooth_colours()
    packed = cv2.cvtColor(truth, to_yuv)  # H×W×2: Y and alternately U, V
    decoded = to_opencv(message(packed, encoding))
    assert decoded.shape == (HEIGHT, WIDTH, 3)
    assert np.array_equal(decoded, cv2.cvtColor(packed, from_yuv))
    assert np.abs(decoded.astype(int) - truth).mean() < 3


@pytest.mark.parametrize('encoding, chroma_order, code', [
    ('nv12', (1, 2), cv2.COLOR_YUV2BGR_NV12),  # U then V
    ('nv21', (2, 1), cv2.COLOR_YUV2BGR_NV21),  # V then U
])
def test_nv12_and_nv21_frames_decode_at_full_size_as_opencv(encoding, chroma_order, code):
    truth = smooth_colours()
    i420 = cv2.cvtColor(truth, cv2.COLOR_BGR2YUV_I420)  # Y, then the U plane, then the V plane
    y = i420[:HEIGHT]
    planes = i420[HEIGHT:].reshape(2, HEIGHT // 2, WIDTH // 2)  # U, V at quarter size
    chroma = np.empty((HEIGHT // 2, WIDTH), np.uint8)
    chroma[:, 0::2] = planes[chroma_order[0] - 1]
    chroma[:, 1::2] = planes[chroma_order[1] - 1]
    stored = np.vstack([y, chroma])
    msg = message(stored, encoding)
    assert (msg.height, msg.width) == (HEIGHT, WIDTH)
    decoded = to_opencv(msg)
    assert decoded.shape == (HEIGHT, WIDTH, 3)
    assert np.array_equal(decoded, cv2.cvtColor(stored, code))
    assert np.abs(decoded.astype(int) - truth).mean() < 3


@pytest.mark.parametrize('bigendian', [False, True])
@pytest.mark.parametrize('encoding, order', [
    ('rgb16', [2, 1, 0]), ('bgr16', [0, 1, 2]), ('rgba16', [2, 1, 0]), ('bgra16', [0, 1, 2])])
def test_16_bit_colour_frames_keep_every_bit(encoding, order, bigendian):
    rng = np.random.default_rng(5)
    stored = rng.integers(0, 65536, (HEIGHT, WIDTH, len(encoding) - 2), dtype=np.uint16)
    decoded = to_opencv(message(stored, encoding, bigendian=bigendian))
    assert decoded.dtype == np.uint16
    assert np.array_equal(decoded, stored[:, :, order])


@pytest.mark.parametrize('encoding, stored, expected', [
    ('bayer_rggb8', mosaic(colour_blocks(), 'rggb'), 'bgr8'),
    ('bayer_gbrg16', mosaic(colour_blocks(np.uint16), 'gbrg'), 'bgr16'),
    ('yuyv', cv2.cvtColor(smooth_colours(), cv2.COLOR_BGR2YUV_YUYV), 'bgr8'),
    ('rgb8', smooth_colours(), 'rgb8'),
    ('rgba16', np.zeros((HEIGHT, WIDTH, 4), np.uint16), 'rgba16'),
])
def test_mosaics_and_yuv_are_converted_before_resampling_colour_frames_are_kept(
        encoding, stored, expected):
    pixels, encoding_out = resamplable_pixels(message(stored, encoding))
    assert encoding_out == expected and pixels.shape[:2] == (HEIGHT, WIDTH)


@pytest.mark.parametrize('encoding, width, height, reason', [
    ('uyvy', 63, 48, 'odd width'), ('nv12', 64, 47, 'odd height'), ('nv21', 63, 48, 'odd width')])
def test_subsampled_chroma_needs_even_sizes(encoding, width, height, reason):
    msg = SimpleNamespace(height=height, width=width, encoding=encoding, is_bigendian=0,
                          step=2 * width, data=bytes(4 * width * height))
    with pytest.raises(ImageEncodingError, match=reason):
        to_opencv(msg)


def test_a_short_nv12_frame_is_refused_with_what_it_lacks():
    msg = SimpleNamespace(height=HEIGHT, width=WIDTH, encoding='nv12', is_bigendian=0,
                          step=WIDTH, data=bytes(WIDTH * HEIGHT))  # the Y plane alone
    with pytest.raises(ImageEncodingError, match=f'for {HEIGHT * 3 // 2} rows of step'):
        to_opencv(msg)
