"""The per-box distance transform and candidates equal the whole raster's, bit for bit."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planner.box_dt import apart, candidate_maxima_in, mask_rects, weighted_dt
from planner.peaks import candidate_maxima


def _scene(seed: int) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int, int, int]]]:
    """A raster with blobs of touching discs in three boxes 20+ pixels apart (one at the
    raster's edge), weights in (0, 1] with some zeros, and the frame boxes."""
    rng = np.random.default_rng(seed)
    roi = np.zeros((150, 200), np.uint8)
    boxes = [(0, 0, 60, 50), (90, 10, 150, 70), (30, 95, 110, 150)]
    for x0, y0, x1, y1 in boxes:
        for _ in range(int(rng.integers(3, 9))):
            c = (int(rng.integers(x0 + 3, x1 - 3)), int(rng.integers(y0 + 3, y1 - 3)))
            cv2.circle(roi, c, int(rng.integers(3, 8)), 255, -1)
    cut = np.zeros_like(roi)
    for x0, y0, x1, y1 in boxes:  # nothing outside the boxes
        cut[y0:y1, x0:x1] = roi[y0:y1, x0:x1]
    weight = rng.uniform(0.2, 1.0, roi.shape).astype(np.float32)
    weight[rng.random(roi.shape) < 0.05] = 0.0
    return cut, weight, boxes


@pytest.mark.parametrize("seed", range(12))
def test_per_box_dt_and_candidates_equal_the_whole_rasters(seed):
    roi, weight, boxes = _scene(seed)
    inner = cv2.bitwise_and(roi, roi, mask=np.greater(weight, 0).view(np.uint8))
    whole = cv2.distanceTransform(inner, cv2.DIST_L2, cv2.DIST_MASK_5) * weight
    rects = mask_rects(roi, boxes, (0, 0))
    assert len(rects) == 3 and apart(rects)
    dt = weighted_dt(roi, weight, rects)
    np.testing.assert_array_equal(dt, whole)
    for floor in (0.5, 1.5, 3.0):
        ref, got = candidate_maxima(whole, floor), candidate_maxima_in(dt, floor, rects)
        np.testing.assert_array_equal(got.u, ref.u)
        np.testing.assert_array_equal(got.v, ref.v)
        np.testing.assert_array_equal(got.values, ref.values)


def test_rects_that_touch_are_not_apart():
    assert apart([(0, 0, 5, 5), (6, 0, 9, 5)])
    assert not apart([(0, 0, 5, 5), (5, 0, 9, 5)])
    assert not apart([(0, 0, 5, 5), (2, 2, 3, 3)])


def test_boxes_without_mask_pixels_give_no_rect():
    roi = np.zeros((40, 40), np.uint8)
    roi[5:9, 5:9] = 255
    assert mask_rects(roi, [(0, 0, 20, 20), (25, 25, 40, 40)], (0, 0)) == [(4, 4, 10, 10)]
