"""Thick distance-transform peaks (planner.thick_peaks): blur-merged touching particles are
split at their ridges, a single particle is kept. Independent numbers: discs drawn at known
centres, their convex hull filled as blur fills it, and OpenCV's own distance transform."""

from __future__ import annotations

import math

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.thick_peaks import SPLIT_THICK, split_thick

R = 9.0  # particle radius, pixels


def filled_discs(centres: np.ndarray, radius: float, size: int = 96) -> np.ndarray:
    """float32 DT of the convex hull of the discs (their gaps filled, as blur fills them)."""
    mask = np.zeros((size, size), np.uint8)
    angle = np.linspace(0, 2 * math.pi, 64, endpoint=False)
    ring = np.concatenate(
        [c + radius * np.column_stack([np.cos(angle), np.sin(angle)]) for c in centres]
    )
    cv2.fillConvexPoly(mask, cv2.convexHull(np.rint(ring).astype(np.int32)), 255)
    return cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_5)


def top(dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.unravel_index(int(np.argmax(dt)), dt.shape)
    return np.array([[float(u), float(v)]]), np.array([dt[v, u]], np.float32)


def triple(centre: np.ndarray, turn: float) -> np.ndarray:
    """Three touching discs of radius R around ``centre`` (2 R apart)."""
    a = turn + np.arange(3) * 2 * math.pi / 3
    return centre + (2 * R / math.sqrt(3)) * np.column_stack([np.cos(a), np.sin(a)])


@settings(max_examples=40, deadline=None)
@given(st.floats(44.0, 52.0), st.floats(44.0, 52.0), st.floats(0.0, 2 * math.pi))
def test_a_filled_triple_is_split_into_its_three_particles(x, y, turn):
    truth = triple(np.array([x, y]), turn)
    dt = filled_discs(truth, R)
    centres, values = top(dt)
    assert values[0] > SPLIT_THICK * R  # the junction: 1 + 1 / sqrt(3) radii deep
    got, got_values = split_thick(centres, values, dt, R)
    assert got.shape == (3, 2) and got_values.shape == (3,)
    nearest = np.linalg.norm(truth[:, None] - got[None], axis=2)
    assert np.all(nearest.min(axis=1) < 0.35 * R)  # each particle found once, near its centre
    assert sorted(nearest.argmin(axis=1).tolist()) == [0, 1, 2]


@settings(max_examples=30, deadline=None)
@given(st.floats(1.32, 1.55), st.floats(44.0, 52.0), st.floats(44.0, 52.0))
def test_one_large_particle_is_kept(scale, x, y):
    dt = filled_discs(np.array([[x, y]]), scale * R)
    centres, values = top(dt)
    assert values[0] > SPLIT_THICK * R
    got, got_values = split_thick(centres, values, dt, R)
    np.testing.assert_array_equal(got, centres)
    np.testing.assert_array_equal(got_values, values)


def test_peaks_of_single_particles_are_returned_as_they_are():
    centres = np.array([[20.0, 20.0], [40.0, 20.0]])
    values = np.array([R, 1.2 * R], np.float32)
    dt = np.zeros((60, 60), np.float32)
    got, got_values = split_thick(centres, values, dt, R)
    assert got is centres and got_values is values


def test_a_thick_peak_at_the_raster_edge_is_looked_at_inside_it():
    truth = triple(np.array([14.0, 14.0]), 0.3)  # the circle runs past the edge
    dt = filled_discs(truth, R, size=40)
    centres, values = top(dt)
    got, _ = split_thick(centres, values, dt, R)
    assert np.all(np.isfinite(got))
    assert got.shape[0] >= 1
