"""Blobs of a particle mask that are no particles on the table: the gate's strip beyond the
table's edge (the box's floor, delivered candies) and, without a known table region, strips
along the frame's border (the floor, a wall). (Moved from ``planner.perception``.)
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from planner.calibration import GATE_STRIP
from planner.region_info import region_info


def attached_strip(mask: np.ndarray, region: np.ndarray) -> np.ndarray:
    """The mask where the region is ``GATE_STRIP`` (the gate's opening beyond the table's
    edge) kept only next to a blob on the table's part of the region (a straggler balanced
    on the edge: its disc reaches at most a diameter, about 1.5 strip widths, past the
    table's part), and set to 255 there; the box's floor or delivered candies seen along
    the strip are dropped (their ridge would outnumber the particles' peaks and set the
    radius, and the particles on the table would be taken for walls).

    Args:
        mask: uint8 (H, W), non-zero on particle pixels (modified in place and returned).
        region: uint8 (H, W), 255 on the table, ``GATE_STRIP`` on the strip, 0 elsewhere.
    """
    info = region_info(region)
    x, y, w, h = info.strip_bbox
    if w == 0:
        return mask
    limit = 1.5 * info.strip_width
    pad = int(math.ceil(limit)) + 1
    H, W = mask.shape
    x0, y0, x1, y1 = max(0, x - pad), max(0, y - pad), min(W, x + w + pad), min(H, y + h + pad)
    sub = mask[y0:y1, x0:x1]
    piece = region[y0:y1, x0:x1]
    strip = cv2.compare(piece, np.full_like(piece, GATE_STRIP), cv2.CMP_EQ)
    if not cv2.countNonZero(cv2.bitwise_and(sub, strip)):
        return mask  # nothing on the strip
    table_side = (piece == 255) & (sub > 0)
    in_strip = strip > 0
    if not table_side.any():
        sub[in_strip] = 0
        return mask
    far = cv2.distanceTransform(np.where(table_side, 0, 255).astype(np.uint8), cv2.DIST_L2, 3)
    count, labels = cv2.connectedComponents(np.where(sub > 0, 255, 0).astype(np.uint8))
    reach = np.zeros(count, bool)
    reach[labels[table_side]] = True
    reach[0] = False
    keep = reach[labels[in_strip]] & (far[in_strip] <= limit)
    sub[in_strip] = np.where(keep, 255, 0).astype(np.uint8)
    return mask


def drop_border_strips(mask: np.ndarray) -> np.ndarray:
    """The mask without blobs along the frame's border that are no particles: blobs that
    touch the border and span more than a third of the frame's width or height, or cover
    more than 5 % of it (the floor, a wall or the box around a table that does not fill
    the frame; without a known table region nothing else tells them from particles)."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = mask.shape
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    bw, bh = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
    border = (x == 0) | (y == 0) | (x + bw == w) | (y + bh == h)
    big = (bw > w / 3) | (bh > h / 3) | (stats[:, cv2.CC_STAT_AREA] > 0.05 * h * w)
    drop = border & big
    drop[0] = False
    if not np.any(drop):
        return mask
    keep = np.where(drop, 0, 255).astype(np.uint8)
    keep[0] = 0
    return keep[labels]
