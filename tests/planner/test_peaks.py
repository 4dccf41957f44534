"""Window maxima of a distance transform against the dense whole-raster definition."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.peaks import candidate_maxima, window_maxima
from planner.synthetic import place_discs, render_discs


def dense_window_maxima(dt: np.ndarray, half: int, floor: float) -> set[tuple[int, int]]:
    """Pixels (u, v) with dt > floor that are >= every pixel of their window, after adding
    the tie-breaking ramp (u mod p + p (v mod p)) * 1e-5 to the whole raster."""
    size = 2 * half + 1
    ranked = dt
    if size < 16:
        period = min(size + 1, 16)
        k = np.arange(period, dtype=np.float32)
        block = (k[None, :] + period * k[:, None]) * np.float32(1e-5)
        reps = (-(-dt.shape[0] // period), -(-dt.shape[1] // period))
        ranked = dt + np.tile(block, reps)[: dt.shape[0], : dt.shape[1]]
    top = cv2.dilate(ranked, np.ones((size, size), np.uint8))
    v, u = np.nonzero((ranked >= top) & (dt > np.float32(floor)))
    return set(zip(u.tolist(), v.tolist(), strict=True))


def disc_dt(seed: int, n: int, radius: float, shape=(120, 160)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = place_discs(rng, n, radius, size=shape, layout="pile", touching_fraction=0.5)
    image = render_discs(centres, radius, size=shape, seed=seed).image
    mask = cv2.inRange(cv2.cvtColor(image, cv2.COLOR_RGB2HSV), (0, 85, 39), (179, 255, 255))
    return cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_5)


@settings(max_examples=30)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(1, 25),
    radius=st.floats(2.5, 8.0),
    half=st.integers(1, 9),
)
def test_window_maxima_match_the_dense_definition(seed, n, radius, half):
    dt = disc_dt(seed, n, radius)
    floor = 0.5 * radius
    maxima = candidate_maxima(dt, 1.0)
    u, v = window_maxima(dt, maxima, half, floor)
    assert set(zip(u.tolist(), v.tolist(), strict=True)) == dense_window_maxima(dt, half, floor)
    order = v * dt.shape[1] + u
    assert np.all(np.diff(order) > 0)  # row-major, like cv2.findNonZero


@pytest.mark.parametrize("half", [1, 3, 8])
def test_window_maxima_at_the_raster_edge(half):
    dt = disc_dt(3, 6, 6.0, shape=(60, 80))[5:-5, 7:-3].copy()  # discs cut by the edge
    maxima = candidate_maxima(dt, 1.0)
    u, v = window_maxima(dt, maxima, half, 2.0)
    assert set(zip(u.tolist(), v.tolist(), strict=True)) == dense_window_maxima(dt, half, 2.0)


def test_plateaus_give_one_peak():
    dt = np.zeros((20, 30), np.float32)
    dt[5:9, 5:12] = 3.0  # a flat plateau: exactly one maximum per window
    maxima = candidate_maxima(dt, 1.0)
    u, v = window_maxima(dt, maxima, 3, 1.0)
    assert len(u) == len(dense_window_maxima(dt, 3, 1.0)) >= 1
