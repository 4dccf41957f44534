"""The weighted distance transform and its candidate peaks over a mask's separate boxes.

``planner.perception`` takes the distance transform (DT) of the particle mask over the
mask's bounding box. When the table difference examined several boxes apart
(``planner.table_difference.pixel_boxes``: a pile's subgroups), the mask is zero between
them and most of that bounding box is background; this computes the same DT, and the same
``planner.peaks.candidate_maxima``, over each box's own mask rectangle (its mask's bounding
box and one pixel more) and pastes them into the bounding box's raster, bit for bit:

* a DT value is the chamfer distance to the nearest zero pixel (OpenCV sums integer mask
  weights, exactly); each rectangle's one-pixel ring is zero, and from any zero pixel
  beyond the ring, a path into the rectangle (steps of at most (2, 1)) passes a ring pixel
  that is at least as close, so the nearest zero of a pixel in the rectangle lies in it;
  outside the rectangles the DT is 0, as it is over the whole box;
* the candidates' quantisation uses the maximum over all the rectangles (the whole DT's)
  and their 3x3 test is local (the rectangles' rings are 0 in both); they are returned in
  the bounding box's row-major order, as ``cv2.findNonZero`` of the whole raster gives.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from planner.peaks import _RECT3, Maxima


def mask_rects(
    roi: np.ndarray, boxes: list[tuple[int, int, int, int]], origin: tuple[int, int]
) -> list[tuple[int, int, int, int]]:
    """Rectangles (x0, y0, x1, y1) in ``roi``'s pixels: each box's mask pixels' bounding
    box, one pixel more on each side (within ``roi``); boxes without mask pixels are left
    out. ``boxes``: frame rectangles (x0, y0, x1, y1); ``origin``: ``roi``'s top-left pixel
    in the frame."""
    h, w = roi.shape
    ox, oy = origin
    rects = []
    for bx0, by0, bx1, by1 in boxes:
        u0, v0 = max(0, bx0 - ox), max(0, by0 - oy)
        u1, v1 = min(w, bx1 - ox), min(h, by1 - oy)
        if u0 >= u1 or v0 >= v1:
            continue
        x, y, bw, bh = cv2.boundingRect(roi[v0:v1, u0:u1])
        if bw == 0:
            continue
        x, y = x + u0, y + v0
        rects.append((max(0, x - 1), max(0, y - 1), min(w, x + bw + 1), min(h, y + bh + 1)))
    return rects


def apart(rects: list[tuple[int, int, int, int]]) -> bool:
    """True when no two rectangles overlap or touch (each DT then stays within its own)."""
    for k, (a0, b0, a1, b1) in enumerate(rects):
        for c0, d0, c1, d1 in rects[k + 1 :]:
            if a0 <= c1 and c0 <= a1 and b0 <= d1 and d0 <= b1:
                return False
    return True


def weighted_dt(
    roi: np.ndarray, weight: np.ndarray, rects: list[tuple[int, int, int, int]]
) -> np.ndarray:
    """float32 DT of ``roi`` where ``weight`` > 0, times ``weight``, computed over the
    rectangles only (0 elsewhere): ``perception``'s weighted DT of the whole raster."""
    dt = np.zeros(roi.shape, np.float32)
    for x0, y0, x1, y1 in rects:
        part = roi[y0:y1, x0:x1]
        w = weight[y0:y1, x0:x1]
        inner = cv2.bitwise_and(part, part, mask=np.greater(w, 0).view(np.uint8))
        out = dt[y0:y1, x0:x1]
        out[...] = cv2.distanceTransform(inner, cv2.DIST_L2, cv2.DIST_MASK_5)
        out *= w
    return dt


def candidate_maxima_in(
    dt: np.ndarray, floor: float, rects: list[tuple[int, int, int, int]]
) -> Maxima:
    """``planner.peaks.candidate_maxima(dt, floor)`` for a DT that is 0 outside the
    rectangles, looking only inside them (same candidates, same order)."""
    top = max(float(cv2.minMaxLoc(dt[y0:y1, x0:x1])[1]) for x0, y0, x1, y1 in rects)
    scale = min(16.0, 250.0 / max(top, 1e-6))
    level = math.floor(scale * floor - 0.5) - 1
    us, vs = [], []
    for x0, y0, x1, y1 in rects:
        quantised = cv2.convertScaleAbs(dt[y0:y1, x0:x1], alpha=scale)
        near_max = cv2.compare(cv2.add(quantised, 1), cv2.dilate(quantised, _RECT3), cv2.CMP_GE)
        _, above = cv2.threshold(quantised, level, 255, cv2.THRESH_BINARY)
        found = cv2.findNonZero(cv2.bitwise_and(near_max, above))
        if found is not None:
            uv = found.reshape(-1, 2).astype(int)
            us.append(uv[:, 0] + x0)
            vs.append(uv[:, 1] + y0)
    if not us:
        empty = np.zeros(0, int)
        return Maxima(empty, empty, np.zeros(0, np.float32))
    u, v = np.concatenate(us), np.concatenate(vs)
    order = np.lexsort((u, v))  # row-major, as findNonZero over the whole raster
    u, v = u[order], v[order]
    return Maxima(u, v, dt[v, u])


def weight_over(
    weight: np.ndarray, origin: tuple[int, int], rect: tuple[int, int, int, int]
) -> np.ndarray:
    """The weight (top-left pixel at ``origin``, 0 outside it) over the frame's rectangle
    ``rect`` (x0, y0, x1, y1): a view when the weight's box holds the rectangle (the mask's
    pixels always lie in it), else a zero-padded copy."""
    ox, oy = origin
    x0, y0, x1, y1 = rect
    h, w = weight.shape
    if ox <= x0 and oy <= y0 and x1 <= ox + w and y1 <= oy + h:
        return weight[y0 - oy : y1 - oy, x0 - ox : x1 - ox]
    out = np.zeros((y1 - y0, x1 - x0), np.float32)
    ix0, iy0 = max(x0, ox), max(y0, oy)
    ix1, iy1 = min(x1, ox + w), min(y1, oy + h)
    if ix0 < ix1 and iy0 < iy1:
        out[iy0 - y0 : iy1 - y0, ix0 - x0 : ix1 - x0] = weight[
            iy0 - oy : iy1 - oy, ix0 - ox : ix1 - ox
        ]
    return out
