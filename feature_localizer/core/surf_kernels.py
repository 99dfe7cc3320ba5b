"""Compiled inner loops of SURF (numba, cached on disk): box filters, Haar wavelets, windows.

Each function works on the integral image ``S`` of a zero-padded image (``S[r, c]`` is the sum
of the padded image above and left of ``(r, c)``) and coordinates already shifted by the pad.
See `feature_localizer.core.surf` for the algorithm and the paper's sections.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, fastmath=False)
#: Relative weight of Dxy in the Hessian determinant, balancing the box approximation (3.2).
DXY_WEIGHT = 0.9
_offsets = np.arange(-6, 7, dtype=np.float64)
#: Gaussian (σ = 2s) weights of the orientation samples at offsets -6..6 (units of s).
_ORIENTATION_WEIGHT = np.exp(-(_offsets[:, None] ** 2 + _offsets[None, :] ** 2) / 8.0)
_grid = np.arange(20, dtype=np.float64) - 9.5
#: Gaussian (σ = 3.3s) weights of the 20×20 descriptor samples.
_DESCRIPTOR_WEIGHT = np.exp(-(_grid[:, None] ** 2 + _grid[None, :] ** 2) / (2 * 3.3 ** 2))


@_jit
def _box(S, top, left, height, width):  # type: ignore[no-untyped-def]
    """Sum of the box of rows [top, top + height) and columns [left, left + width)."""
    bottom, right = top + height, left + width
    return S[bottom, right] - S[top, right] - S[bottom, left] + S[top, left]


@_jit
def octave_responses(S, margin, sizes, step, rows, cols):  # type: ignore[no-untyped-def]
    """Area-normalised det(H) and trace(H) of each filter size of an octave (3.1-3.3).

    At the sample points (i step, j step): two float32 arrays of shape (len(sizes), rows, cols).
    Dyy is the whole (2 lobe - 1) × size box minus three times its middle lobe (weights +1, -2,
    +1); Dxx the same transposed; Dxy four lobe × lobe boxes around the centre with a one-pixel
    gap. The rows of the integral image each box needs are taken once per output row.
    """
    layers = sizes.shape[0]
    det = np.empty((layers, rows, cols), np.float32)
    trace = np.empty((layers, rows, cols), np.float32)
    for layer in range(layers):
        size = sizes[layer]
        lobe = size // 3
        half = size // 2
        inverse_area = 1.0 / (size * size)
        for i in range(rows):
            y = i * step + margin
            yy_top, yy_bottom = S[y - half], S[y + half + 1]
            mid_top, mid_bottom = S[y - lobe // 2], S[y - lobe // 2 + lobe]
            xx_top, xx_bottom = S[y - lobe + 1], S[y + lobe]
            xy_top, xy_centre, xy_below, xy_bottom = S[y - lobe], S[y], S[y + 1], S[y + 1 + lobe]
            for j in range(cols):
                x = j * step + margin
                a, b = x - lobe + 1, x + lobe
                dyy = ((yy_bottom[b] - yy_top[b] - yy_bottom[a] + yy_top[a])
                       - 3.0 * (mid_bottom[b] - mid_top[b] - mid_bottom[a] + mid_top[a]))
                a, b = x - half, x + half + 1
                c, d = x - lobe // 2, x - lobe // 2 + lobe
                dxx = ((xx_bottom[b] - xx_top[b] - xx_bottom[a] + xx_top[a])
                       - 3.0 * (xx_bottom[d] - xx_top[d] - xx_bottom[c] + xx_top[c]))
                a, b, c, d = x - lobe, x, x + 1, x + 1 + lobe
                top_left = xy_centre[b] - xy_top[b] - xy_centre[a] + xy_top[a]
                top_right = xy_centre[d] - xy_top[d] - xy_centre[c] + xy_top[c]
                bottom_left = xy_bottom[b] - xy_below[b] - xy_bottom[a] + xy_below[a]
                bottom_right = xy_bottom[d] - xy_below[d] - xy_bottom[c] + xy_below[c]
                dxy = (top_left + bottom_right - top_right - bottom_left) * inverse_area
                dxx *= inverse_area
                dyy *= inverse_area
                det[layer, i, j] = dxx * dyy - (DXY_WEIGHT * dxy) ** 2
                trace[layer, i, j] = dxx + dyy
    return det, trace


@_jit
def local_maxima(det, threshold):  # type: ignore[no-untyped-def]
    """Points above ``threshold`` that exceed their 26 neighbours in position and scale (3.3).

    Only inner layers and inner points are candidates. Returns (layer, row, column) arrays.
    """
    layers, rows, cols = det.shape
    found_layer, found_row, found_col = [], [], []
    for layer in range(1, layers - 1):
        for i in range(1, rows - 1):
            for j in range(1, cols - 1):
                value = det[layer, i, j]
                if value <= threshold:
                    continue
                is_max = True
                for dl in range(-1, 2):
                    for di in range(-1, 2):
                        for dj in range(-1, 2):
                            if (dl != 0 or di != 0 or dj != 0) and \
                                    det[layer + dl, i + di, j + dj] >= value:
                                is_max = False
                                break
                        if not is_max:
                            break
                    if not is_max:
                        break
                if is_max:
                    found_layer.append(layer)
                    found_row.append(i)
                    found_col.append(j)
    return (np.array(found_layer, np.int64), np.array(found_row, np.int64),
            np.array(found_col, np.int64))


@_jit
def _haar(S, y, x, half, limit_r, limit_c):  # type: ignore[no-untyped-def]
    """Haar responses (x: right minus left, y: bottom minus top) of size 2 half at (y, x)."""
    r0 = min(max(y - half, 0), limit_r)
    r1 = min(max(y, 0), limit_r)
    r2 = min(max(y + half, 0), limit_r)
    c0 = min(max(x - half, 0), limit_c)
    c1 = min(max(x, 0), limit_c)
    c2 = min(max(x + half, 0), limit_c)
    left = S[r2, c1] - S[r0, c1] - S[r2, c0] + S[r0, c0]
    right = S[r2, c2] - S[r0, c2] - S[r2, c1] + S[r0, c1]
    top = S[r1, c2] - S[r0, c2] - S[r1, c0] + S[r0, c0]
    bottom = S[r2, c2] - S[r1, c2] - S[r2, c0] + S[r1, c0]
    scale = 1.0 / (half * half)
    return (right - left) * scale, (bottom - top) * scale


@_jit
def orientations(S, margin, xs, ys, scales):  # type: ignore[no-untyped-def]
    """Dominant orientation (radians) of each keypoint (4.1).

    Haar responses of size 4s at the points of radius < 6s (step s) around the keypoint,
    Gaussian-weighted (σ = 2s); a window of π/3 slides round in steps of π/20 and the longest
    sum vector of the responses inside it gives the orientation.
    """
    n = xs.shape[0]
    out = np.zeros(n, np.float64)
    limit_r, limit_c = S.shape[0] - 1, S.shape[1] - 1
    dxs = np.empty(109, np.float64)
    dys = np.empty(109, np.float64)
    angles = np.empty(109, np.float64)
    for k in range(n):
        s = scales[k]
        half = max(1, int(round(2.0 * s)))
        count = 0
        for i in range(-6, 7):
            for j in range(-6, 7):
                if i * i + j * j >= 36:
                    continue
                y = int(round(ys[k] + j * s)) + margin
                x = int(round(xs[k] + i * s)) + margin
                dx, dy = _haar(S, y, x, half, limit_r, limit_c)
                weight = _ORIENTATION_WEIGHT[i + 6, j + 6]
                dxs[count] = dx * weight
                dys[count] = dy * weight
                angles[count] = math.atan2(dy, dx) % (2.0 * math.pi)
                count += 1
        # windows over the responses sorted by angle (and again 2π on, for the wrap-around)
        order = np.argsort(angles[:count])
        sorted_angles = np.empty(2 * count, np.float64)
        prefix_x = np.zeros(2 * count + 1, np.float64)
        prefix_y = np.zeros(2 * count + 1, np.float64)
        for q in range(2 * count):
            p = order[q % count]
            sorted_angles[q] = angles[p] + (2.0 * math.pi if q >= count else 0.0)
            prefix_x[q + 1] = prefix_x[q] + dxs[p]
            prefix_y[q + 1] = prefix_y[q] + dys[p]
        best_length, best_angle = -1.0, 0.0
        for w in range(40):
            start = w * math.pi / 20.0
            lo = np.searchsorted(sorted_angles, start)
            hi = np.searchsorted(sorted_angles, start + math.pi / 3.0)
            sum_x = prefix_x[hi] - prefix_x[lo]
            sum_y = prefix_y[hi] - prefix_y[lo]
            length = sum_x * sum_x + sum_y * sum_y
            if length > best_length:
                best_length, best_angle = length, math.atan2(sum_y, sum_x)
        out[k] = best_angle % (2.0 * math.pi)
    return out


@_jit
def descriptors(S, margin, xs, ys, scales, thetas, extended):  # type: ignore[no-untyped-def]
    """SURF descriptors (4.1), one row per keypoint.

    4×4 sub-regions of 5×5 samples of size-2s Haar responses in a 20s window rotated by theta,
    Gaussian-weighted (σ = 3.3s), unit-normalised.
    """
    n = xs.shape[0]
    per_region = 8 if extended else 4
    out = np.zeros((n, 16 * per_region), np.float32)
    limit_r, limit_c = S.shape[0] - 1, S.shape[1] - 1
    values = np.zeros(16 * per_region, np.float64)
    for k in range(n):
        s = scales[k]
        half = max(1, int(round(s)))
        c, sn = math.cos(thetas[k]), math.sin(thetas[k])
        values[:] = 0.0
        for row in range(20):
            v = row - 9.5
            for col in range(20):
                u = col - 9.5
                x = int(round(xs[k] + s * (u * c - v * sn))) + margin
                y = int(round(ys[k] + s * (u * sn + v * c))) + margin
                dx, dy = _haar(S, y, x, half, limit_r, limit_c)
                weight = _DESCRIPTOR_WEIGHT[row, col]
                rx = (dx * c + dy * sn) * weight
                ry = (-dx * sn + dy * c) * weight
                base = ((row // 5) * 4 + col // 5) * per_region
                if extended:
                    if ry >= 0.0:
                        values[base] += rx
                        values[base + 2] += abs(rx)
                    else:
                        values[base + 1] += rx
                        values[base + 3] += abs(rx)
                    if rx >= 0.0:
                        values[base + 4] += ry
                        values[base + 6] += abs(ry)
                    else:
                        values[base + 5] += ry
                        values[base + 7] += abs(ry)
                else:
                    values[base] += rx
                    values[base + 1] += ry
                    values[base + 2] += abs(rx)
                    values[base + 3] += abs(ry)
        norm = math.sqrt((values * values).sum())
        if norm > 1e-12:
            for q in range(values.shape[0]):
                out[k, q] = values[q] / norm
    return out
