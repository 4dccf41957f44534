"""``centres_from_image`` (the loop's path) gives exactly ``detect_on_table``'s centres.

The loop groups with the cell's own particle radius, so its path skips the radius estimate
``detect_on_table`` also returns; the centres must not change. Independent numbers: the
synthetic frames' own centres, mapped by their homography."""

from __future__ import annotations

import numpy as np
import pytest

from planner.calibration import CameraCalibration, LensDistortion, pixels_to_table
from planner.camera_scene import centres_from_image, detect_on_table
from planner.synthetic import make_scene_image, synthetic_homography
from planner.table_tracker import TableTracker
from planner.workspace import Workspace

WS = Workspace(table_x=(-0.30, 0.30), table_y=(-0.22, 0.22), box_x=(0.30, 0.40))


def calibrations():
    H = synthetic_homography((480, 640), 1e-3)
    K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
    return [H, CameraCalibration(H, K), CameraCalibration(H, K, LensDistortion(k1=1e-3))]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_loop_path_finds_the_same_centres_as_detect_on_table(seed):
    synthetic = make_scene_image(140, seed=seed, layout="pile")
    for calibration in calibrations():
        tracker_a, tracker_b = TableTracker(), TableTracker()
        for _ in range(2):  # a fresh field, then the kept one
            seen = detect_on_table(synthetic.image, calibration, WS, tracker=tracker_a)
            got = centres_from_image(synthetic.image, calibration, WS, tracker=tracker_b)
            np.testing.assert_array_equal(got, seen.centres)
        assert (tracker_b.fits, tracker_b.reuses) == (1, 1)


def test_the_loop_path_finds_the_synthetic_pile():
    synthetic = make_scene_image(140, seed=3, layout="pile")
    H = synthetic_homography((480, 640), 1e-3)
    truth = pixels_to_table(H, synthetic.centres_px)
    got = centres_from_image(synthetic.image, H, WS)
    assert abs(got.shape[0] - truth.shape[0]) <= 0.02 * truth.shape[0]
    nearest = np.linalg.norm(truth[:, None] - got[None], axis=2).min(axis=1)
    assert np.median(nearest) < 0.5e-3  # half a pixel, metres


def test_an_empty_table_gives_no_centres():
    blank = np.full((480, 640, 3), 120, np.uint8)
    H = synthetic_homography((480, 640), 1e-3)
    got = centres_from_image(blank, H, WS)
    assert got.shape == (0, 2)
    assert detect_on_table(blank, H, WS).radius_m is None
