"""Homography fit: exact recovery, agreement with OpenCV's findHomography, degenerate input."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.calibration import (
    area_scale,
    check_homography,
    fit_homography,
    pixels_to_table,
    table_to_pixels,
)
from planner.errors import InvalidInput
from planner.synthetic import synthetic_homography

CORNERS_PX = np.array([[40.0, 30.0], [600.0, 35.0], [610.0, 450.0], [30.0, 440.0]])


def _apply(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    hom = np.column_stack([pts, np.ones(len(pts))]) @ H.T
    return hom[:, :2] / hom[:, 2:]


def _random_homography(rng: np.random.Generator) -> np.ndarray:
    """A top-down camera (metres per pixel ~1 mm) with a small tilt and rotation."""
    theta = rng.uniform(-math.pi, math.pi)
    s = rng.uniform(5e-4, 2e-3)
    c, d = math.cos(theta) * s, math.sin(theta) * s
    H = np.array([[c, -d, rng.uniform(-0.3, 0.3)], [-d, -c, rng.uniform(-0.3, 0.3)], [0, 0, 1]])
    H[2, :2] = rng.uniform(-2e-4, 2e-4, 2)
    return H


def test_four_points_recover_the_homography():
    H = synthetic_homography((480, 640), 1e-3)
    fitted = fit_homography(CORNERS_PX, _apply(H, CORNERS_PX))
    np.testing.assert_allclose(fitted, H / H[2, 2], atol=1e-10)


@settings(max_examples=30)
@given(seed=st.integers(0, 2**32 - 1))
def test_random_homographies_round_trip(seed):
    rng = np.random.default_rng(seed)
    H = _random_homography(rng)
    px = rng.uniform([0, 0], [640, 480], (8, 2))
    fitted = fit_homography(px, _apply(H, px))
    probe = rng.uniform([0, 0], [640, 480], (20, 2))
    np.testing.assert_allclose(pixels_to_table(fitted, probe), _apply(H, probe), atol=1e-9)
    np.testing.assert_allclose(table_to_pixels(fitted, _apply(H, probe)), probe, atol=1e-6)


def test_noisy_least_squares_agrees_with_opencv():
    rng = np.random.default_rng(7)
    H = _random_homography(rng)
    px = rng.uniform([0, 0], [640, 480], (30, 2))
    table = _apply(H, px) + rng.normal(0, 2e-4, (30, 2))
    ours = fit_homography(px, table)
    theirs, _ = cv2.findHomography(px, table, 0)
    probe = rng.uniform([0, 0], [640, 480], (50, 2))
    np.testing.assert_allclose(_apply(ours, probe), _apply(theirs, probe), atol=2e-4)
    np.testing.assert_allclose(_apply(ours, probe), _apply(H, probe), atol=5e-4)


def test_area_scale_of_a_similarity():
    H = synthetic_homography((480, 640), 2e-3)
    assert area_scale(H, np.array([10.0, 20.0])) == pytest.approx(4e-6)


@pytest.mark.parametrize(
    ("px", "table"),
    [
        (CORNERS_PX[:3], CORNERS_PX[:3] * 1e-3),  # three points
        ([[0, 0], [1, 1], [2, 2], [3, 3]], [[0, 0], [1, 0], [1, 1], [0, 1]]),  # collinear
        ([[0, 0], [1, 0], [1, 1], [0, 1]], [[0, 0], [1, 1], [2, 2], [3, 3]]),
        ([[5, 5]] * 4, [[0, 0], [1, 0], [1, 1], [0, 1]]),  # coincident
        ([[0, 0], [1, 0], [2, 0], [0, 1]], [[0, 0], [1, 0], [1, 1], [0, 1]]),  # three on a line
        (CORNERS_PX, CORNERS_PX[:3]),  # shapes differ
        ([[0, 0], [1, 0], [1, np.nan], [0, 1]], [[0, 0], [1, 0], [1, 1], [0, 1]]),
        ([[0, 0], [1, 0], [1, np.inf], [0, 1]], [[0, 0], [1, 0], [1, 1], [0, 1]]),
        ("four points", [[0, 0], [1, 0], [1, 1], [0, 1]]),
    ],
)
def test_degenerate_correspondences(px, table):
    with pytest.raises(InvalidInput):
        fit_homography(px, table)


@pytest.mark.parametrize(
    "H", [np.eye(2), np.zeros((3, 3)), [[1, 0, 0], [0, 1, 0], [0, 0, np.nan]], "H", np.ones((3, 3))]
)
def test_bad_homographies(H):
    with pytest.raises(InvalidInput):
        check_homography(H)
    with pytest.raises(InvalidInput):
        pixels_to_table(H, [[0.0, 0.0]])


def test_point_on_the_horizon():
    H = np.array([[1.0, 0, 0], [0, 1.0, 0], [1.0, 0, -5.0]])  # w = u - 5
    with pytest.raises(InvalidInput, match="infinity"):
        pixels_to_table(H, [[5.0, 3.0]])


def test_table_region_keeps_a_particle_against_a_wall_end_in_the_opening():
    # 0.5 mm pixels over the table; a particle pressed against the upper gate wall's end, in
    # the opening (the case of the episode-models test), and one on the wall's footprint
    from planner.calibration import CameraCalibration, table_region
    from planner.workspace import default_workspace

    ws = default_workspace()
    H = synthetic_homography((1200, 1200), 0.0005)
    region = table_region(H, ws, (1200, 1200))
    cal = CameraCalibration(H, np.eye(3))
    (wx, wy), r = ws.walls[0][0], ws.particle_radius_m  # the wall's end at the opening
    t = ws.wall_thickness_m / 2
    g = np.linspace(-r, r, 21)
    dx, dy = (a.ravel() for a in np.meshgrid(g, g))
    inside = dx**2 + dy**2 <= r**2
    disk = np.c_[wx - t + dx[inside], wy - r + dy[inside]]  # touching the end, in the gap
    u, v = np.rint(cal.to_image(disk)).astype(int).T
    assert np.mean(region[v, u] > 0) > 0.8  # most of the particle is seen, its centre too
    u, v = np.rint(cal.to_image(np.array([[wx - t, wy - r]]))).astype(int).T
    assert region[v[0], u[0]] == 255
    u, v = np.rint(cal.to_image(np.array([[wx, wy + 0.01]]))).astype(int).T
    assert np.all(region[v, u] == 0)  # the wall itself stays out
