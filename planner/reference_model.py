"""The table's colour field from a frame of the empty table (``sheepdog analyze
--background``), scaled to the current frame's exposure. (Moved from ``planner.background``.)
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from planner.background import CELL, TABLE_TOLERANCES, TableModel, cells, lab_jacobian, to_lab
from planner.errors import InvalidInput


def reference_model(
    empty_rgb: np.ndarray, image_rgb: np.ndarray, img_cells: np.ndarray | None = None
) -> TableModel:
    """The colour field of a frame of the empty table, at the exposure of ``image_rgb``.

    The reference's lightness is scaled by the median ratio of the two frames' cell
    lightness (the table dominates both), so a change of exposure between the reference
    and the frame is not taken for particles.

    Raises:
        InvalidInput: the reference is not uint8 RGB of the frame's size.
    """
    if not (isinstance(empty_rgb, np.ndarray) and empty_rgb.dtype == np.uint8):
        raise InvalidInput("the background (empty-table) frame must be a uint8 RGB image")
    if empty_rgb.shape != image_rgb.shape:
        raise InvalidInput(
            f"the background frame is {empty_rgb.shape[1]}x{empty_rgb.shape[0]} pixels but the "
            f"image is {image_rgb.shape[1]}x{image_rgb.shape[0]}: they must match"
        )
    h, w = image_rgb.shape[:2]
    blurred = cv2.GaussianBlur(empty_rgb, (0, 0), 1.0)
    ref_cells = cells(blurred)
    img_cells = cells(image_rgb) if img_cells is None else img_cells
    ratio = img_cells.sum(axis=2) / np.maximum(ref_cells.sum(axis=2), 1.0)
    gain = float(np.median(ratio))
    if not (math.isfinite(gain) and gain > 0):
        gain = 1.0
    rgb = blurred.astype(np.float32) * np.float32(gain)
    table_rgb = np.median(ref_cells.reshape(-1, 3), axis=0) * gain
    jac = lab_jacobian(table_rgb)
    diff = cv2.transform(img_cells - ref_cells * np.float32(gain), jac)
    candidates = np.where(np.linalg.norm(diff, axis=2) > TABLE_TOLERANCES[-1] / 2, 255, 0)
    candidates = candidates.astype(np.uint8)
    size = (candidates.shape[1] * CELL, candidates.shape[0] * CELL)
    candidates = cv2.resize(candidates, size, interpolation=cv2.INTER_NEAREST)[:h, :w]
    return TableModel(
        lab=to_lab(np.clip(rgb, 0, 255)),
        rgb=rgb,
        jacobian=jac,
        cell=1,
        table=to_lab(table_rgb[None, None, :].astype(np.float32))[0, 0],
        region=np.full((h, w), 255, np.uint8),
        candidates=candidates,
        shape=(h, w),
    )
