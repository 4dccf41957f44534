"""Pixels that differ from the table's colour model: the particle mask and the distance
transform's weights (``planner.perception``'s default segmentation). (Moved from
``planner.background``.)
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from planner.background import CELL, LOCAL_KERNEL, ONES, PILE_FRACTION, RECT3, TableModel

BOX_GAP = 4
"""Cells without a candidate that part two boxes examined on their own (32 pixels: each
box then has one cell of margin and at least two cells lie between them)."""


def field_in(model: TableModel, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    """float32 (y1 - y0, x1 - x0, 3): the model's RGB field over a pixel rectangle
    (bilinear between cell centres)."""
    if model.cell == 1:
        return model.rgb[y0:y1, x0:x1]
    if model.full_rgb is not None:
        return model.full_rgb[y0:y1, x0:x1]
    c = model.cell
    cx0, cy0 = max(0, x0 // c - 1), max(0, y0 // c - 1)
    cx1 = min(model.rgb.shape[1], -(-x1 // c) + 1)
    cy1 = min(model.rgb.shape[0], -(-y1 // c) + 1)
    piece = model.rgb[cy0:cy1, cx0:cx1]
    up = cv2.resize(piece, ((cx1 - cx0) * c, (cy1 - cy0) * c), interpolation=cv2.INTER_LINEAR)
    ox, oy = x0 - cx0 * c, y0 - cy0 * c
    return up[oy : oy + (y1 - y0), ox : ox + (x1 - x0)]


def difference_mask(
    image_rgb: np.ndarray,
    model: TableModel,
    floor: float,
    fractions: tuple[float, float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels that differ from the table: ``(mask, weight)``, uint8 and float32 (H, W).

    Only the cells ``model.candidates`` marks (and one cell around them, in the boxes of
    ``pixel_boxes``) are examined. A
    pixel of ``mask`` has a Delta E from the field above ``floor`` (raised to
    ``PILE_FRACTION`` of the median Delta E above it, the particles' typical contrast) and above
    ``fractions[0]`` of the largest Delta E within ``LOCAL_HALF`` pixels (each particle's
    own contrast, so a blurred edge is cut near its middle whatever the colour), keeps to
    the model's region (no smoothing: a 3x3 median would fill the narrow necks between
    touching particles; specks never make a centre, which needs a DT peak of r / 2).
    ``weight`` is that relative contrast over ``fractions[1]``, at most 1: below 1 where
    blur has filled the gap between two touching particles (paler than their cores), so a
    distance transform weighted by it keeps a saddle between their centres, while the
    milder shading inside one particle (a sphere's darker rim) stays at 1. ``weight`` is 0
    (the distance transform's background) on the mask's inner pixels (all of their 3x3
    neighbourhood in the mask) in a valley of Delta E, at most ``fractions[2]`` of its
    closing over ``LOCAL_KERNEL``: the interstice between touching particles, filled when
    blur spreads their darker rims over it (dark beans on a light table), where no paler
    gap is left for the weighting. Both are empty when no cell differs from the table.
    """
    mask, weight, origin, _ = difference_boxed(image_rgb, model, floor, fractions)
    return mask, full_frame(weight, origin, mask.shape)


def full_frame(weight: np.ndarray, origin: tuple[int, int], shape: tuple[int, ...]) -> np.ndarray:
    """A boxed float32 weight (h, w) whose top-left pixel is ``origin`` = (x, y) placed in a
    zero frame of ``shape`` (H, W); the weight itself when it already is the whole frame."""
    if weight.shape == shape:
        return weight
    x, y = origin
    full = np.zeros(shape, np.float32)
    full[y : y + weight.shape[0], x : x + weight.shape[1]] = weight
    return full


def difference_boxed(
    image_rgb: np.ndarray,
    model: TableModel,
    floor: float,
    fractions: tuple[float, float, float],
) -> tuple[np.ndarray, np.ndarray, tuple[int, int], list[tuple[int, int, int, int]]]:
    """``difference_mask`` with the weight only over the examined boxes' bounding box (one
    pixel more on each side, within the frame; 0 outside it): ``(mask, weight, (x, y),
    boxes)``, ``weight`` (h, w) float32 with its top-left pixel at (x, y) of the frame, and
    the examined boxes (x0, y0, x1, y1), which hold every mask pixel. The mask is (H, W).
    A frame's full weight is most of a megabyte of zeros that the distance transform never
    reads; allocating and faulting it in cost more than the thresholds themselves."""
    h, w = model.shape
    mask = np.zeros((h, w), np.uint8)
    boxes = pixel_boxes(model)
    if not boxes:
        return mask, np.zeros((0, 0), np.float32), (0, 0), []
    bx0 = max(0, min(b[0] for b in boxes) - 1)
    by0 = max(0, min(b[1] for b in boxes) - 1)
    bx1 = min(w, max(b[2] for b in boxes) + 1)
    by1 = min(h, max(b[3] for b in boxes) + 1)
    weight = np.zeros((by1 - by0, bx1 - bx0), np.float32)
    deltas = [_delta(image_rgb, model, box) for box in boxes]
    # every other pixel of the frame's even rows and columns
    samples = [
        d[y0 % 2 :: 2, x0 % 2 :: 2].ravel() for d, (x0, y0, _, _) in zip(deltas, boxes, strict=True)
    ]
    sample = samples[0] if len(samples) == 1 else np.concatenate(samples)
    sample = sample[sample > floor]
    if sample.size:  # far below the particles' typical contrast is table (noise, a stain)
        floor = max(floor, PILE_FRACTION * float(np.median(sample)))
    for delta, box in zip(deltas, boxes, strict=True):
        _threshold(delta, box, model, floor, fractions, mask, weight, (bx0, by0))
    return mask, weight, (bx0, by0), boxes


def _delta(image_rgb: np.ndarray, model: TableModel, box: tuple[int, int, int, int]) -> np.ndarray:
    """float32 Delta E from the field over one box: |jacobian @ (pixel - field)|, the
    products written over the difference (in place: one 3-channel buffer, not four)."""
    x0, y0, x1, y1 = box
    piece = field_in(model, x0, y0, x1, y1)
    diff = cv2.subtract(image_rgb[y0:y1, x0:x1], piece, dtype=cv2.CV_32F)
    cv2.transform(diff, model.jacobian, dst=diff)
    cv2.multiply(diff, diff, dst=diff)
    delta = cv2.transform(diff, ONES)
    return cv2.sqrt(delta, dst=delta)


def pixel_boxes(model: TableModel) -> list[tuple[int, int, int, int]]:
    """Pixel rectangles (x0, y0, x1, y1) to examine: the candidate cells and one cell around
    them, split into separate boxes where ``BOX_GAP`` or more cells without a candidate part
    them (rows, then columns within, then rows within those: a pile's subgroups or strings
    cost their own area, not their bounding box's); one box for a full-resolution model."""
    h, w = model.shape
    c = model.cell
    if c == 1:
        x, y, bw, bh = cv2.boundingRect(model.candidates)
        if bw == 0:
            return []
        m = CELL
        return [(max(0, x - m), max(0, y - m), min(w, x + bw + m), min(h, y + bh + m))]
    on = model.candidates > 0
    out = []
    for r0, r1 in _runs(on.any(axis=1)):
        band = on[r0:r1]
        for c0, c1 in _runs(band.any(axis=0)):
            for s0, s1 in _runs(band[:, c0:c1].any(axis=1)):
                y0, y1 = r0 + s0, r0 + s1
                out.append((max(0, (c0 - 1) * c), max(0, (y0 - 1) * c),
                            min(w, (c1 + 1) * c), min(h, (y1 + 1) * c)))  # fmt: skip
    return out


def _runs(active: npt.ArrayLike) -> list[tuple[int, int]]:
    """[start, end) of the runs of ``active`` (1-D bool), runs fewer than ``BOX_GAP``
    apart joined."""
    idx = np.flatnonzero(active)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) >= BOX_GAP + 1)
    starts = [int(idx[0]), *(int(v) for v in idx[breaks + 1])]
    ends = [*(int(v) + 1 for v in idx[breaks]), int(idx[-1]) + 1]
    return list(zip(starts, ends, strict=True))


def _threshold(
    delta: np.ndarray,
    box: tuple[int, int, int, int],
    model: TableModel,
    floor: float,
    fractions: tuple[float, float, float],
    mask: np.ndarray,
    weight: np.ndarray,
    origin: tuple[int, int] = (0, 0),
) -> None:
    """``difference_mask``'s thresholds over one box (writes ``mask`` and ``weight``, whose
    top-left pixel is ``origin`` of the frame). The same operations as a chain of fresh
    arrays, written into three scratch buffers (the same values, bit for bit)."""
    x0, y0, x1, y1 = box
    c = model.cell
    low_floor = float(np.float32(floor))
    peak = cv2.dilate(delta, LOCAL_KERNEL)
    # above both bounds is above their maximum (one comparison, the same pixels)
    scratch = np.multiply(peak, np.float32(fractions[0]))
    cv2.max(scratch, low_floor, dst=scratch)
    roi = cv2.compare(delta, scratch, cv2.CMP_GT)
    gap = cv2.max(peak, low_floor)
    cv2.divide(delta, gap, dst=gap)
    cv2.min(gap, 1.0, dst=gap)  # the relative contrast
    if model.pixel_region is not None:
        allowed = model.pixel_region[y0:y1, x0:x1]
    elif c > 1:
        piece = model.region[y0 // c : -(-y1 // c), x0 // c : -(-x1 // c)]
        allowed = cv2.resize(piece, (piece.shape[1] * c, piece.shape[0] * c),
                             interpolation=cv2.INTER_NEAREST)  # fmt: skip
        ox, oy = x0 - (x0 // c) * c, y0 - (y0 // c) * c
        allowed = allowed[oy : oy + (y1 - y0), ox : ox + (x1 - x0)]
    else:
        allowed = model.region[y0:y1, x0:x1]
    cv2.bitwise_and(roi, allowed, dst=roi)
    mask[y0:y1, x0:x1] = roi
    np.multiply(gap, np.float32(1.0 / fractions[1]), out=gap)
    cv2.min(gap, 1.0, dst=gap)
    # a valley of Delta E narrower than the window: below its closing (a step from a pale
    # particle to a vivid neighbour is no valley; the filled interstice between discs is)
    closed = cv2.erode(peak, LOCAL_KERNEL, dst=scratch)
    cv2.max(closed, low_floor, dst=closed)
    np.multiply(closed, np.float32(fractions[2]), out=closed)
    low = cv2.compare(delta, closed, cv2.CMP_LE)
    kept = cv2.subtract(roi, cv2.erode(roi, RECT3))  # the mask's edge pixels ...
    cv2.bitwise_or(kept, cv2.bitwise_not(low, dst=low), dst=kept)  # ... and the contrasted ones
    wx, wy = x0 - origin[0], y0 - origin[1]
    cv2.bitwise_and(
        gap, gap, dst=weight[wy : wy + (y1 - y0), wx : wx + (x1 - x0)], mask=kept
    )  # 0: filled interstices
