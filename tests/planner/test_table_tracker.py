"""The table model kept between frames (planner.table_tracker) finds what a fresh fit finds.

The reference is the same detection without a tracker (each frame fitted on its own), on
synthetic frames whose truth is known; a tracker must give the same particles while the table
looks the same, and fit anew when the exposure or the region changes."""

from __future__ import annotations

import numpy as np

from planner.perception import detect_particles
from planner.synthetic import make_scene_image, render_discs
from planner.table_tracker import TableTracker


def frames(count):
    return [make_scene_image(140, seed=s, layout="pile") for s in range(count)]


def test_later_frames_reuse_the_field_and_find_what_a_fresh_fit_finds():
    tracker = TableTracker()
    for synthetic in frames(4):  # the particles move, the table stays
        fresh = detect_particles(synthetic.image)
        kept = detect_particles(synthetic.image, tracker=tracker)
        assert kept.centres_px.shape == fresh.centres_px.shape
        np.testing.assert_allclose(kept.centres_px, fresh.centres_px, atol=0.5)
        assert abs(kept.centres_px.shape[0] - 140) <= 0.02 * 140
    assert (tracker.fits, tracker.reuses) == (1, 3)


def test_a_change_of_exposure_or_region_fits_anew():
    tracker = TableTracker()
    first, second = frames(2)
    detect_particles(first.image, tracker=tracker)
    darker = np.clip(second.image.astype(np.float32) * 0.8, 0, 255).astype(np.uint8)
    fresh = detect_particles(darker)
    kept = detect_particles(darker, tracker=tracker)
    assert tracker.fits == 2  # the table's lightness moved by far more than the drift bound
    np.testing.assert_array_equal(kept.centres_px, fresh.centres_px)
    region = np.zeros(darker.shape[:2], np.uint8)
    region[20:460, 20:620] = 255
    np.testing.assert_array_equal(
        detect_particles(darker, region=region, tracker=tracker).centres_px,
        detect_particles(darker, region=region).centres_px,
    )
    assert tracker.fits == 3


def test_a_frame_of_another_size_fits_anew():
    tracker = TableTracker()
    synthetic = frames(1)[0]
    detect_particles(synthetic.image, tracker=tracker)
    half = np.ascontiguousarray(synthetic.image[:240, :320])
    np.testing.assert_array_equal(
        detect_particles(half, tracker=tracker).centres_px, detect_particles(half).centres_px
    )
    assert tracker.fits == 2


def test_another_table_under_the_same_particles_fits_anew():
    synthetic = frames(1)[0]
    tracker = TableTracker()
    detect_particles(synthetic.image, tracker=tracker)
    repainted = render_discs(synthetic.centres_px, synthetic.radius_px, table_grey=90, seed=5)
    fresh = detect_particles(repainted.image)
    kept = detect_particles(repainted.image, tracker=tracker)
    assert tracker.fits == 2  # a table 50 levels darker is far past the drift bound
    np.testing.assert_array_equal(kept.centres_px, fresh.centres_px)
    assert abs(kept.centres_px.shape[0] - synthetic.centres_px.shape[0]) <= 3
