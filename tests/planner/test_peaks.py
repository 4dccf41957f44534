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


def _ring(n: int, distance: float, start: float = 0.0) -> np.ndarray:
    a = start + 2 * np.pi * np.arange(n) / n
    return distance * np.column_stack([np.cos(a), np.sin(a)])


@pytest.mark.parametrize("angle", [0.0, 0.3, 1.1])
def test_drop_junctions_drops_the_filled_junction_of_three_touching_discs(angle):
    """Three touching discs (centres 2 r apart, 2 r / sqrt(3) from their centroid) and the
    junction's peak at the centroid: the centres stay, the junction goes."""
    from planner.peaks import drop_junctions

    r = 5.0
    centres = np.vstack([_ring(3, 2 * r / np.sqrt(3), angle), [[0.0, 0.0]]]) + [40.0, 30.0]
    values = np.array([5.0, 5.1, 4.9, 4.0])
    kept = drop_junctions(centres, values, r)
    np.testing.assert_array_equal(kept, centres[:3])


def test_drop_junctions_keeps_both_sides_of_two_junctions():
    """Four touching discs in a rhombus (two triangles sharing an edge) with a peak on each
    filled junction: the two junctions are 2 r / sqrt(3) apart, so the shared edge's two
    centres are crowded only through them; dropping the junctions one at a time keeps all
    four centres (dropping every crowded peak at once lost the shared edge's two)."""
    from planner.peaks import drop_junctions

    r = 5.0
    h = np.sqrt(3) * r
    discs = np.array([[0.0, -h], [-r, 0.0], [r, 0.0], [0.0, h]])
    junctions = np.array([[0.0, -h / 3], [0.0, h / 3]])
    centres = np.vstack([discs, junctions]) + [50.0, 50.0]
    values = np.array([5.0, 5.0, 5.0, 5.0, 4.2, 4.1])
    np.testing.assert_array_equal(drop_junctions(centres, values, r), centres[:4])


def test_drop_junctions_keeps_two_of_three_touching_peaks_pulled_together():
    """The peaks a realistic camera gave three touching dark candies in a dim corner (dev
    frame, seed 35; r = 5 px): the filled junction pulled them within 1.5 r of one another
    and of a junction peak, so every peak had two or more close neighbours and all four were
    dropped. One at a time: the first two peaks have three close neighbours each and the
    lower goes; then the second has two (the last pair's) and goes; the last two are 7.6 px
    apart, above 7.5, and stay."""
    from planner.peaks import drop_junctions

    centres = np.array([[107.8, 311.1], [112.0, 314.0], [114.5, 314.4], [107.1, 315.9]])
    values = np.array([5.79, 6.2, 6.2, 5.39])
    d = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    assert (np.sum(d < 7.5, axis=1) - 1).tolist() == [3, 3, 2, 2]  # the geometry as stated
    np.testing.assert_array_equal(drop_junctions(centres, values, 5.0), centres[2:])


def _drop_crowded_reference(centres: np.ndarray, values: np.ndarray, radius: float) -> np.ndarray:
    """The one-at-a-time rule written plainly: while some kept peak has two or more kept
    peaks within 1.5 r, drop the one with the most (then the lower, then the later)."""
    n = centres.shape[0]
    d = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    close = (d * d < (1.5 * radius) ** 2) & ~np.eye(n, dtype=bool)
    keep = np.ones(n, bool)
    while True:
        count = (close & keep[None, :]).sum(axis=1)
        count[~keep] = -1
        top = count.max(initial=-1)
        if top < 2:
            return keep
        ties = np.flatnonzero(count == top)
        low = ties[values[ties] == values[ties].min()]
        keep[low.max()] = False


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 60),
    spacing=st.floats(0.5, 2.5),
    levels=st.integers(1, 4),
)
def test_drop_crowded_is_the_plain_one_at_a_time_rule(seed, n, spacing, levels):
    """The heap's order equals re-taking the most crowded peak after each drop (peaks on a
    jittered chain and scatter, few distinct values so that ties happen)."""
    from planner.peaks import _drop_crowded

    rng = np.random.default_rng(seed)
    r = 5.0
    chain = np.cumsum(rng.normal(0.0, 1.0, (n, 2)), axis=0) * spacing * r / 2
    values = rng.integers(0, levels, n).astype(np.float32) + 4.0
    n = chain.shape[0]
    d2 = ((chain[:, None] - chain[None]) ** 2).sum(axis=2)
    i, j = np.nonzero((d2 < (1.5 * r) ** 2) & ~np.eye(n, dtype=bool))
    got = _drop_crowded(i, j, values, n)
    np.testing.assert_array_equal(got, _drop_crowded_reference(chain, values, r))
