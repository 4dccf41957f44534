"""Binary closing with a Euclidean disc, on bit-packed rows (the group outlines' closing).

``close_disc`` gives exactly OpenCV's ``morphologyEx(MORPH_CLOSE)`` with the disc kernel on
a raster padded with background, but about twice as fast on a sparse 500x380 mask: OpenCV
visits every kernel pixel (pi r^2 of them) for every raster pixel, while here each raster
row is a run of 64-bit words and the disc is taken apart into a few operations on them.

The disc kernel (pixels whose centre is within r of the middle) is symmetric and each of
its rows is an interval: row dy spans [-w(dy), w(dy)], with w non-increasing in |dy|. So it
is the union of rectangles [-w_k, w_k] x [-h_k, h_k], one per distinct half-width w_k
(h_k the largest |dy| whose row reaches w_k), and

    dilate(M, disc) = OR_k dilate_columns(dilate_rows(M, w_k), h_k).

Row dilations are built up from one another (a dilation by [-s, s] after one by
[-w, w] is one by [-(w + s), w + s], and [-w, w] + {-s, 0, s} is that interval when
s <= 2 w + 1), each costing three shifted ORs of the packed words; the column dilations are
nested in the same way (ORs of the rows above and below). Erosion is the same with AND.
Bits shifted in from outside the raster are background, which is the padded closing.
"""

from __future__ import annotations

import math
import sys
from functools import lru_cache

import cv2
import numpy as np

_WORD = 64


def disc_kernel(radius_px: float) -> np.ndarray:
    """uint8 structuring element: the pixels whose centre is within ``radius_px`` of the middle."""
    return _disc_kernel(float(radius_px)).copy()


@lru_cache(maxsize=32)
def _disc_kernel(radius_px: float) -> np.ndarray:
    """``disc_kernel``, built once per radius (read-only)."""
    reach = int(math.floor(radius_px))
    off = np.arange(-reach, reach + 1)
    kernel = (off[:, None] ** 2 + off[None, :] ** 2 <= radius_px * radius_px).astype(np.uint8)
    kernel.setflags(write=False)
    return kernel


def _steps(start: int, stop: int) -> list[int]:
    """Shifts s_1, s_2, ... that grow an interval [-start, start] to [-stop, stop] by
    Minkowski sums with {-s, 0, s} (each s <= 2 * current + 1, so no gap opens)."""
    out = []
    while start < stop:
        s = min(stop - start, 2 * start + 1, _WORD - 1)
        out.append(s)
        start += s
    return out


@lru_cache(maxsize=32)
def _plan(radius_px: float) -> tuple[tuple[tuple[int, ...], ...], tuple[tuple[int, ...], ...]]:
    """The disc as (row steps before each rectangle, column steps after each rectangle).

    Rectangle k has half-width w_k (ascending) and half-height h_k (descending); the row
    dilation of rectangle k continues from rectangle k - 1's, and the column dilations are
    nested: after adding rectangle k the running result grows by h_k - h_{k+1} rows.
    """
    kernel = _disc_kernel(radius_px)
    reach = kernel.shape[0] // 2
    half_width = [(int(kernel[reach + dy].sum()) - 1) // 2 for dy in range(reach + 1)]
    widths = sorted(set(half_width))
    heights = [max(dy for dy in range(reach + 1) if half_width[dy] >= w) for w in widths]
    rows = tuple(tuple(_steps(a, b)) for a, b in zip([0, *widths[:-1]], widths, strict=True))
    cols = tuple(tuple(_steps(0, a - b)) for a, b in zip(heights, [*heights[1:], 0], strict=True))
    return rows, cols


def _shift_rows(a: np.ndarray, s: int, combine: np.ufunc) -> np.ndarray:
    """a combined with itself shifted s pixels left and right (flat packed rows, 0 < s < 64).

    The flat array runs row after row; bits carried across a row's end land in the
    padding of the next row, which stays background (see ``close_disc``'s margins).
    """
    up = a << np.uint64(s)
    up[1:] |= a[:-1] >> np.uint64(_WORD - s)
    combine(up, a, out=up)
    down = a >> np.uint64(s)
    down[:-1] |= a[1:] << np.uint64(_WORD - s)
    combine(up, down, out=up)
    return up


def _shift_cols(a: np.ndarray, s: int, stride: int, combine: np.ufunc) -> np.ndarray:
    """a combined with itself shifted s rows up and down (rows of ``stride`` words)."""
    k = s * stride
    out = a.copy()
    combine(out[k:], a[:-k], out=out[k:])
    combine(out[:-k], a[k:], out=out[:-k])
    if combine is np.bitwise_and:  # the rows beyond the raster are background
        out[:k] = 0
        out[-k:] = 0
    return out


def _morph(bits: np.ndarray, radius_px: float, stride: int, combine: np.ufunc) -> np.ndarray:
    """Dilation (``combine`` = OR) or erosion (AND) of packed rows by the disc."""
    row_steps, col_steps = _plan(radius_px)
    rows = bits
    total = bits
    for k, (before, after) in enumerate(zip(row_steps, col_steps, strict=True)):
        for s in before:
            rows = _shift_rows(rows, s, combine)
        total = rows if k == 0 else combine(total, rows)
        for s in after:
            total = _shift_cols(total, s, stride, combine)
    return total


def close_disc(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """Morphological closing of a uint8 mask with a Euclidean disc of radius ``radius_px``.

    The raster is padded with background first, so a group near the border closes as it
    would in the open (OpenCV's own border would count the outside as foreground for the
    erosion and glue the group to the border).

    Args:
        mask: uint8 (H, W), non-zero on foreground.
        radius_px: disc radius in pixels, >= 1.

    Returns:
        uint8 (H, W), 255 on the closing, 0 elsewhere (a new array).
    """
    return np.multiply(closing_bits(mask, radius_px), np.uint8(255))


def closing_bits(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """``close_disc`` as 0/1 (a writable view into a new, wider raster: no copy)."""
    h, w = mask.shape
    r = float(radius_px)
    pad = int(math.ceil(r)) + 1
    if sys.byteorder != "little":  # the word view below assumes little-endian words
        padded = cv2.copyMakeBorder(mask, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
        closed = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, _disc_kernel(r))
        return np.minimum(closed[pad:-pad, pad:-pad], 1)
    # each row: pad, the mask, then >= pad + r background bits, so that nothing the
    # dilation spreads (at most r) reaches the next row through the flat word array
    words = -(-(w + 3 * pad) // _WORD)
    raster = np.zeros((h + 2 * pad, _WORD * words), np.uint8)
    raster[pad : pad + h, pad : pad + w] = mask
    packed = np.packbits(raster, axis=1, bitorder="little")
    bits = packed.view(np.uint64).reshape(-1)
    closed_bits = _morph(_morph(bits, r, words, np.bitwise_or), r, words, np.bitwise_and)
    rows = closed_bits.view(np.uint8).reshape(h + 2 * pad, 8 * words)
    unpacked = np.unpackbits(rows[pad : pad + h], axis=1, bitorder="little")
    return unpacked[:, pad : pad + w]
