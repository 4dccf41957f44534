"""The table's colour model kept from frame to frame of one camera (one episode, one cell).

``planner.background.estimate_model`` fits the table's colour field from each frame: the
mode of its cells' colours, two rounds of smoothing over the table cells, the field at full
resolution. Between two frames of the same camera the table itself does not change, only
where the particles lie; so a ``TableTracker`` fits the field once and, for each later
frame, checks that the table still looks the same before reusing it:

* **drift check**: the CIELab distance between the frame's cells and the kept field, over
  the cells the field was fitted on. When at least ``MIN_SUPPORT_SHARE`` of them are still
  table (within the tolerance; the others are covered by particles now) and their median
  distance is at most ``DRIFT_DE`` (sensor noise moves an 8 x 8 cell's mean by well under
  1 unit; a change of exposure or light by several), the field is kept;
* otherwise (the light or exposure changed, a new camera, another table) it is fitted anew.

Either way the cells that differ from the table (where particles are looked for) are this
frame's own, found against the field with the same tolerance as a fresh fit's last pass.
The kept model also holds the field at full resolution, so each frame's difference is a
slice of it, not an interpolation. A tracker belongs to one camera and region; give it
another region and it fits anew.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from planner.background import TableModel, cells, estimate_model, lab_distance, to_lab
from planner.table_difference import field_in

DRIFT_DE = 2.0
"""Largest median CIELab distance of the table's cells from the kept field."""
MIN_SUPPORT_SHARE = 0.5
"""Least share of the field's table cells that must still look like table."""


@dataclass
class TableTracker:
    """Keeps one camera's table model between frames (see the module notes).

    Attributes:
        fits: how many times the field was fitted anew (for the benchmark and tests).
        reuses: how many frames reused the kept field.
    """

    fits: int = 0
    reuses: int = 0
    _model: TableModel | None = field(default=None, repr=False)
    _region: np.ndarray | None = field(default=None, repr=False)

    def model(
        self,
        image_rgb: np.ndarray,
        region: np.ndarray | None,
        tolerance: float,
        rgb_cells: np.ndarray | None = None,
    ) -> TableModel:
        """The table model of this frame: the kept field if the table still matches it,
        else a fresh fit (``estimate_model``'s arguments)."""
        rgb_cells = cells(image_rgb) if rgb_cells is None else rgb_cells
        kept = self._model
        if kept is not None and self._same_setting(kept, image_rgb, region):
            model = _reuse(kept, rgb_cells, tolerance)
            if model is not None:
                self.reuses += 1
                return model
        model = estimate_model(image_rgb, region, tolerance, rgb_cells)
        h, w = model.shape
        model = replace(model, full_rgb=np.ascontiguousarray(field_in(model, 0, 0, w, h)))
        self._model, self._region = model, region
        self.fits += 1
        return model

    def _same_setting(
        self, kept: TableModel, image_rgb: np.ndarray, region: np.ndarray | None
    ) -> bool:
        if kept.shape != image_rgb.shape[:2]:
            return False
        if region is None or self._region is None:
            return region is None and self._region is None
        return region is self._region or bool(np.array_equal(region, self._region))


def _reuse(kept: TableModel, rgb_cells: np.ndarray, tolerance: float) -> TableModel | None:
    """The kept model with this frame's candidate cells, or None when the table drifted."""
    if kept.support is None or kept.searched is None or not kept.support.any():
        return None
    lab = to_lab(rgb_cells)
    if lab.shape != kept.lab.shape:
        return None
    distance = lab_distance(lab, kept.lab)
    on_support = distance[kept.support]
    still = on_support < tolerance
    if np.count_nonzero(still) < MIN_SUPPORT_SHARE * on_support.size:
        return None
    if float(np.median(on_support[still])) > DRIFT_DE:
        return None
    non_table = np.where(distance < tolerance, 0, 255).astype(np.uint8)
    return replace(kept, candidates=np.bitwise_and(non_table, kept.searched))
