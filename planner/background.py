"""The table's colour, estimated from the frame itself (or from a frame of the empty table).

Particles are whatever differs from the table (the spec's default segmentation), so the
first step is a model of what the table looks like at each pixel: a CIELab colour field
(L 0..100, a and b about -128..127, as OpenCV's float conversion gives) that may vary
slowly across the frame (vignetting, a soft shadow, uneven light). Estimated on a coarse
grid of ``CELL`` x ``CELL`` pixel cells (block means):

1. the table's colour is the mode of the cells' colours (a 3-D histogram, bins of
   ``MODE_BIN`` units), refined to the median of the cells near it;
2. twice: the cells within ``tolerance`` of the current field are table cells (25 units,
   then 12 around the smooth field), and the field is their normalised Gaussian average
   (standard deviation ``SMOOTH_CELLS`` cells), which bridges the cells a pile covers;
3. the region where particles may be: every cell except the solid non-table areas
   connected to the frame's border that cover more than ``OUTSIDE_SHARE`` of the frame
   (the floor, walls and box around a table that does not fill the frame; a pile of
   particles that large touching the frame's border would be taken for them too). A
   caller that knows where the table is (a calibrated cell) passes that region instead.

With a reference frame of the empty table (``reference_model``) the field is that frame
(lightly smoothed) scaled to the current exposure, and every pixel may hold particles:
everything static, shadows included, is background.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

CELL = 8
MODE_BIN = 4.0
SMOOTH_CELLS = 6.0
SMOOTH_BOX = 15  # two passes: standard deviation sqrt(2 (15^2 - 1) / 12) = 6.1 cells
OUTSIDE_SHARE = 0.05
TABLE_TOLERANCES = (25.0, 12.0)
LOCAL_HALF = 3
ONES = np.ones((1, 3), np.float32)
RECT3 = np.ones((3, 3), np.uint8)
PILE_FRACTION = 0.3
LOCAL_KERNEL = np.ones((2 * LOCAL_HALF + 1, 2 * LOCAL_HALF + 1), np.uint8)


@dataclass(frozen=True, eq=False)
class TableModel:
    """The table's expected CIELab colour across the frame.

    Attributes:
        lab: float32 (h, w, 3) colour field, CIELab; one entry per ``cell`` x ``cell`` block.
        rgb: float32 (h, w, 3) the same field in RGB levels (0..255).
        jacobian: (3, 3) CIELab per RGB level at the table's colour: Delta E of a pixel is
            measured as |jacobian @ (pixel - field)|, CIELab linearised at the table.
        cell: pixels per entry along each axis (1 for a full-resolution reference).
        table: (3,) the table's dominant colour (the mode), CIELab.
        region: uint8 (h, w), 255 on the cells where particles may be.
        candidates: uint8 (h, w), 255 on the region's cells that differ from the table.
        shape: (H, W) of the frame the model is for, pixels.
        pixel_region: optional uint8 (H, W): the caller's region at full resolution.
        searched: uint8 (h, w), 255 on the cells searched for particles (None: ``region``).
        support: bool (h, w), the table cells the field was fitted on (None: unknown).
        full_rgb: optional float32 (H, W, 3), ``rgb`` at full resolution (``field_in`` of
            the whole frame), kept by ``planner.table_tracker`` for the frames that follow.
    """

    lab: np.ndarray
    rgb: np.ndarray
    jacobian: np.ndarray
    cell: int
    table: np.ndarray
    region: np.ndarray
    candidates: np.ndarray
    shape: tuple[int, int]
    pixel_region: np.ndarray | None = None
    searched: np.ndarray | None = None
    support: np.ndarray | None = None
    full_rgb: np.ndarray | None = None


def lab_distance(lab: np.ndarray, field: np.ndarray) -> np.ndarray:
    """float32 (h, w) CIELab distance (Delta E 1976) between two (h, w, 3) colour fields."""
    return _distance(lab, field)


def to_lab(rgb: np.ndarray) -> np.ndarray:
    """float32 CIELab (L 0..100) of a uint8 or float32 (0..255) RGB array."""
    return cv2.cvtColor(
        np.multiply(rgb, np.float32(1.0 / 255.0), dtype=np.float32), cv2.COLOR_RGB2Lab
    )


def cells(image_rgb: np.ndarray) -> np.ndarray:
    """float32 (ceil(H / CELL), ceil(W / CELL)[, 3]) block means (edges replicated)."""
    h, w = image_rgb.shape[:2]
    ph, pw = -h % CELL, -w % CELL
    padded = (
        image_rgb
        if ph == pw == 0
        else cv2.copyMakeBorder(image_rgb, 0, ph, 0, pw, cv2.BORDER_REPLICATE)
    )
    size = ((w + pw) // CELL, (h + ph) // CELL)
    return cv2.resize(padded, size, interpolation=cv2.INTER_AREA).astype(np.float32)


def lab_jacobian(rgb: np.ndarray) -> np.ndarray:
    """(3, 3) derivative of CIELab by RGB level at the colour ``rgb`` (3,), central
    differences of OpenCV's conversion (steps of 2 levels, kept inside 0..255)."""
    c = np.clip(np.asarray(rgb, np.float32), 2.0, 253.0)
    steps = np.float32(2.0) * np.eye(3, dtype=np.float32)
    probes = np.vstack([c + steps, c - steps])[None, :, :]
    lab = to_lab(probes)[0]
    return ((lab[:3] - lab[3:]) / np.float32(4.0)).T.astype(np.float32)


def _distance(lab: np.ndarray, field: np.ndarray) -> np.ndarray:
    diff = lab - field
    return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def _mode(lab: np.ndarray) -> np.ndarray:
    """The most common colour of the cells (histogram mode, refined by a median)."""
    flat = lab.reshape(-1, 3)
    q = np.floor(flat / MODE_BIN).astype(np.int64)
    q -= q.min(axis=0)
    dims = q.max(axis=0) + 1
    keys = (q[:, 0] * dims[1] + q[:, 1]) * dims[2] + q[:, 2]
    best = np.bincount(keys).argmax()
    centre = flat[keys == best].mean(axis=0)
    near = flat[np.linalg.norm(flat - centre, axis=1) < 2 * MODE_BIN]
    return near.mean(axis=0).astype(np.float32)


def _smooth(lab: np.ndarray, weight: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Normalised average of the cells with weight 1 (fallback where none is near): two
    passes of a box filter ``SMOOTH_BOX`` cells wide, close to a Gaussian of standard
    deviation ``SMOOTH_CELLS``."""
    w: np.ndarray = weight.astype(np.float32)
    num: np.ndarray = lab * w[:, :, None]
    for _ in range(2):
        num = cv2.blur(num, (SMOOTH_BOX, SMOOTH_BOX), borderType=cv2.BORDER_REFLECT)
        w = cv2.blur(w, (SMOOTH_BOX, SMOOTH_BOX), borderType=cv2.BORDER_REFLECT)
    eps = np.float32(1e-3)
    return (num + eps * fallback) / (w + eps)[:, :, None]


def _outside(non_table: np.ndarray) -> np.ndarray:
    """uint8 mask of the large, solid non-table areas connected to the frame's border.

    Solid: the non-table cells whose 3x3 neighbourhood is all non-table (a scatter of
    particles has few such cells, and they are not connected); the areas of them that
    touch the border and cover more than ``OUTSIDE_SHARE`` of the frame, grown back by one
    cell within the non-table cells, are outside the table.
    """
    solid = cv2.erode(non_table, RECT3)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(solid, connectivity=8)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    large = stats[:, cv2.CC_STAT_AREA] > OUTSIDE_SHARE * non_table.size
    out_labels = np.zeros(count, bool)
    out_labels[border] = large[border]
    out_labels[0] = False
    outside = np.where(out_labels[labels], 255, 0).astype(np.uint8)
    return cv2.bitwise_and(cv2.dilate(outside, RECT3), non_table)


def estimate_model(
    image_rgb: np.ndarray,
    region: np.ndarray | None = None,
    tolerance: float = 12.0,
    rgb_cells: np.ndarray | None = None,
) -> TableModel:
    """The table's colour field estimated from the frame itself (see the module notes).

    Args:
        image_rgb: uint8 (H, W, 3) RGB frame (checked by the caller).
        region: optional uint8 (H, W) mask, non-zero where the table is (particles may be).
        tolerance: CIELab distance within which a cell counts as table in the last pass.
        rgb_cells: ``cells(image_rgb)`` when the caller has it already.
    """
    h, w = image_rgb.shape[:2]
    rgb_cells = cells(image_rgb) if rgb_cells is None else rgb_cells
    lab = to_lab(rgb_cells)
    inside = None
    if region is not None:
        share = cells(region)
        inside = share > 127  # cells mostly on the table: the colour field's support
    table = _mode(lab[inside] if inside is not None and inside.any() else lab)
    field = np.broadcast_to(table, lab.shape).astype(np.float32)
    for tol in (*TABLE_TOLERANCES[:-1], tolerance):
        is_table = _distance(lab, field) < tol
        if inside is not None:
            is_table &= inside
        # the field's support: table cells away from any other (no partly covered cell)
        support = cv2.erode(is_table.view(np.uint8), RECT3).view(bool)
        field = _smooth(lab, support if support.any() else is_table, table)
    non_table = np.where(is_table, 0, 255).astype(np.uint8)
    if inside is not None:
        allowed = np.where(share > 0, 255, 0).astype(np.uint8)
        searched = np.where(inside, 255, 0).astype(np.uint8)
    else:
        allowed = searched = np.asarray(cv2.bitwise_not(_outside(non_table)), np.uint8)
    table_rgb = rgb_cells[is_table].mean(axis=0) if is_table.any() else rgb_cells.mean((0, 1))
    fitted = support if support.any() else is_table
    return TableModel(
        lab=field,
        rgb=_smooth(rgb_cells, fitted, table_rgb),
        jacobian=lab_jacobian(table_rgb),
        cell=CELL,
        table=table,
        region=allowed,
        candidates=cv2.bitwise_and(non_table, searched),
        shape=(h, w),
        pixel_region=region,
        searched=searched,
        support=fitted,
    )
