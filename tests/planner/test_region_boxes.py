"""The table region's cached measures and the boxes the table difference examines.

Numbers come from the constructions (rectangles drawn at known pixels, cells of 8 pixels);
the invariance checks compare against the plain computation the cache or the boxes replace.
"""

from __future__ import annotations

import numpy as np
import pytest

import planner.table_difference as table_difference
from planner.background import CELL, cells, estimate_model
from planner.calibration import GATE_STRIP
from planner.errors import NoParticlesFound
from planner.perception import detect_particles
from planner.region_info import region_cells, region_info
from planner.synthetic import make_scene_image, render_discs
from planner.table_difference import pixel_boxes


def region_with_strip() -> np.ndarray:
    region = np.zeros((480, 640), np.uint8)
    region[20:460, 30:600] = 255
    region[200:280, 600:612] = GATE_STRIP  # 12 px wide, 80 px long
    return region


def test_region_info_measures_the_region_and_its_strip():
    info = region_info(region_with_strip())
    assert info.bbox == (30, 20, 582, 440)
    assert info.strip_bbox == (600, 200, 12, 80)
    assert info.strip_width == pytest.approx(12.0)


def test_a_read_only_region_is_remembered_and_a_writeable_one_measured_each_time():
    region = region_with_strip()
    region.setflags(write=False)
    assert region_info(region) is region_info(region)
    other = region_with_strip()
    other[200:280, 600:612] = 255  # no strip: its own measure, not the cached one
    other.setflags(write=False)
    assert region_info(other).strip_bbox[2] == 0
    writeable = region_with_strip()
    first = region_info(writeable)
    writeable[:, :] = 0
    assert region_info(writeable).bbox[2] == 0 and first.bbox[2] > 0


@pytest.mark.parametrize("bbox", [(30, 20, 582, 440), (5, 3, 17, 9), (0, 0, 640, 480)])
def test_region_cells_equal_the_frames_cells_inside_the_box(bbox):
    image = np.random.default_rng(3).integers(0, 256, (475, 637, 3), dtype=np.uint8)
    full = cells(image)
    grid, inner = region_cells(image, bbox)
    assert grid.shape == full.shape
    x, y, w, h = bbox
    cx0, cy0 = x // CELL, y // CELL
    cx1, cy1 = -(-(x + w) // CELL), -(-(y + h) // CELL)
    np.testing.assert_array_equal(grid[cy0:cy1, cx0:cx1], full[cy0:cy1, cx0:cx1])
    np.testing.assert_array_equal(inner, full[cy0:cy1, cx0:cx1])


def discs_image(centres):
    return render_discs(np.array(centres, float), 6.0, noise=0.0, seed=1).image


def test_far_apart_piles_get_a_box_each_and_near_ones_share_one():
    far = estimate_model(discs_image([(100, 100), (112, 100), (500, 380)]))
    boxes = pixel_boxes(far)
    assert len(boxes) == 2
    extents = [(94, 94, 118, 106), (494, 374, 506, 386)]  # the discs' pixels, x0 y0 x1 y1
    for (u0, v0, u1, v1), (x0, y0, x1, y1) in zip(extents, sorted(boxes), strict=True):
        assert x0 <= u0 and y0 <= v0 and u1 <= x1 and v1 <= y1  # the discs are inside
        # ... and the box is their cells with one cell around, not the frame's width
        assert u0 - 2 * CELL <= x0 and v0 - 2 * CELL <= y0
        assert x1 <= u1 + 2 * CELL and y1 <= v1 + 2 * CELL
    gap = (table_difference.BOX_GAP - 1) * CELL  # fewer than BOX_GAP empty cells between
    near = estimate_model(discs_image([(100, 100), (100 + 12 + gap, 100)]))
    assert len(pixel_boxes(near)) == 1


def test_boxes_find_what_one_bounding_box_finds(monkeypatch):
    for seed in range(3):
        image = make_scene_image(140, seed=seed, layout="clusters").image
        split = detect_particles(image).centres_px
        monkeypatch.setattr(table_difference, "BOX_GAP", 10**6)
        whole = detect_particles(image).centres_px
        monkeypatch.undo()
        assert split.shape == whole.shape
        np.testing.assert_allclose(np.sort(split, axis=0), np.sort(whole, axis=0), atol=0.5)


def test_bad_frames_with_a_region_keep_clear_errors():
    region = region_with_strip()
    with pytest.raises(NoParticlesFound, match="black"):
        detect_particles(np.zeros((480, 640, 3), np.uint8), region=region)
    with pytest.raises(NoParticlesFound, match="saturated"):
        detect_particles(np.full((480, 640, 3), 255, np.uint8), region=region)
    empty = render_discs(np.zeros((0, 2)), 6.0).image
    with pytest.raises(NoParticlesFound, match="no particle"):
        detect_particles(empty, region=region)
