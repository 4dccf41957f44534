"""What perception needs to know of a table region, computed once per region.

The loop passes the same region every frame (``planner.camera_scene`` caches it per
calibration and makes it read-only), so its bounding box and the gate strip's box and width
(``planner.calibration.GATE_STRIP``) are remembered for a read-only region, keyed by the
array itself (a weak reference: a new array is never taken for an old one). A writeable
region may change between calls and is measured each time.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import cv2
import numpy as np

from planner.background import CELL, cells
from planner.calibration import GATE_STRIP

_CACHE: dict[int, tuple[weakref.ref, RegionInfo]] = {}
_CACHE_SIZE = 16


@dataclass(frozen=True)
class RegionInfo:
    """One region's boxes (pixel frame: x right, y down; (x, y, w, h), w = 0 when empty).

    Attributes:
        bbox: the region's non-zero pixels.
        strip_bbox: its ``GATE_STRIP`` pixels (the gate's opening beyond the table's edge).
        strip_width: the strip's width across, pixels (its area over its longer side).
    """

    bbox: tuple[int, int, int, int]
    strip_bbox: tuple[int, int, int, int]
    strip_width: float


def _measure(region: np.ndarray) -> RegionInfo:
    strip = cv2.compare(region, np.full_like(region, GATE_STRIP), cv2.CMP_EQ)
    x, y, w, h = cv2.boundingRect(strip)
    width = cv2.countNonZero(strip) / max(w, h) if w else 0.0
    bbox = cv2.boundingRect(region)
    return RegionInfo(tuple(int(v) for v in bbox), (x, y, w, h), float(width))  # type: ignore[arg-type]


def region_info(region: np.ndarray) -> RegionInfo:
    """The region's ``RegionInfo`` (remembered when the region is read-only)."""
    if region.flags.writeable:
        return _measure(region)
    hit = _CACHE.get(id(region))
    if hit is not None and hit[0]() is region:
        return hit[1]
    info = _measure(region)
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.clear()
    _CACHE[id(region)] = (weakref.ref(region), info)
    return info


def region_cells(
    image_rgb: np.ndarray, bbox: tuple[int, int, int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """``(grid, inner)``: ``planner.background.cells`` of the frame, computed only over the
    cells that meet ``bbox`` (the others repeat the nearest computed cell: callers with a
    region look only at the cells inside it), and those computed cells alone.

    Each computed cell equals the full frame's (the crop starts on the cell grid)."""
    H, W = image_rgb.shape[:2]
    gh, gw = -(-H // CELL), -(-W // CELL)
    x, y, w, h = bbox
    if w == 0:
        full = cells(image_rgb)
        return full, full
    cx0, cy0 = x // CELL, y // CELL
    cx1, cy1 = -(-(x + w) // CELL), -(-(y + h) // CELL)
    inner = cells(image_rgb[cy0 * CELL : min(H, cy1 * CELL), cx0 * CELL : min(W, cx1 * CELL)])
    if inner.shape[:2] == (gh, gw):
        return inner, inner
    grid = cv2.copyMakeBorder(inner, cy0, gh - cy1, cx0, gw - cx1, cv2.BORDER_REPLICATE)
    return grid, inner
