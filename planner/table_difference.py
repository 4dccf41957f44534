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
    h, w = model.shape
    mask = np.zeros((h, w), np.uint8)
    weight = np.zeros((h, w), np.float32)
    boxes = pixel_boxes(model)
    deltas = []
    for x0, y0, x1, y1 in boxes:
        piece = field_in(model, x0, y0, x1, y1)
        diff = cv2.subtract(image_rgb[y0:y1, x0:x1], piece, dtype=cv2.CV_32F)
        lab_diff = cv2.transform(diff, model.jacobian)
        deltas.append(cv2.sqrt(cv2.transform(cv2.multiply(lab_diff, lab_diff), ONES)))
    if not boxes:
        return mask, weight
    # every other pixel of the frame's even rows and columns
    samples = [
        d[y0 % 2 :: 2, x0 % 2 :: 2].ravel() for d, (x0, y0, _, _) in zip(deltas, boxes, strict=True)
    ]
    sample = samples[0] if len(samples) == 1 else np.concatenate(samples)
    sample = sample[sample > floor]
    if sample.size:  # far below the particles' typical contrast is table (noise, a stain)
        floor = max(floor, PILE_FRACTION * float(np.median(sample)))
    for delta, box in zip(deltas, boxes, strict=True):
        _threshold(delta, box, model, floor, fractions, mask, weight)
    return mask, weight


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
) -> None:
    """``difference_mask``'s thresholds over one box (writes ``mask`` and ``weight``)."""
    x0, y0, x1, y1 = box
    c = model.cell
    peak = cv2.dilate(delta, LOCAL_KERNEL)
    # above both bounds is above their maximum (one comparison, the same pixels)
    bound = cv2.max(peak * np.float32(fractions[0]), float(np.float32(floor)))
    roi = cv2.compare(delta, bound, cv2.CMP_GT)
    relative = cv2.min(cv2.divide(delta, cv2.max(peak, float(np.float32(floor)))), 1.0)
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
    gap = cv2.min(relative * np.float32(1.0 / fractions[1]), 1.0)
    # a valley of Delta E narrower than the window: below its closing (a step from a pale
    # particle to a vivid neighbour is no valley; the filled interstice between discs is)
    closed = cv2.max(cv2.erode(peak, LOCAL_KERNEL), float(np.float32(floor)))
    low = cv2.compare(delta, closed * np.float32(fractions[2]), cv2.CMP_LE)
    kept = cv2.subtract(roi, cv2.erode(roi, RECT3))  # the mask's edge pixels ...
    cv2.bitwise_or(kept, cv2.bitwise_not(low), dst=kept)  # ... and the contrasted ones
    cv2.bitwise_and(gap, gap, dst=weight[y0:y1, x0:x1], mask=kept)  # 0: filled interstices
