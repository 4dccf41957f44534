"""The scene stage's shortcuts give bit for bit what the general code gives.

Each shortcut (uint16 component labels, the one-component occupied count, the one-contour
edge, the one-group outline, the trusted Fourier fit, the bare spread of the cohesion) is
compared with the general computation it replaces, on random inputs.
"""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.cohesion import cohesion_metric
from planner.fourier import FourierContour, fit_fourier, resample_closed
from planner.morphology import closing_bits
from planner.outline import _components, outline_groups, rasterise_discs
from planner.outline_raster import edges


def _pile(seed: int, n: int, spread: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A raster of n discs (radius 6 px) scattered over ``spread`` radii, and its centres."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0.0, spread, (n, 2))
    mask, origin = rasterise_discs(centres, 1.0, 1.0 / 6.0)
    return mask, (centres - origin) * 6.0, 6.0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60), spread=st.floats(2.0, 40.0))
def test_uint16_labels_are_opencvs_labels(seed, n, spread):
    mask, _, r = _pile(seed, n, spread)
    closed = closing_bits(mask, r)
    count, labels = _components(closed)
    want_count, want = cv2.connectedComponents(closed, connectivity=8)
    assert labels.dtype == np.uint16
    assert count == want_count
    assert np.array_equal(labels, want)


def test_a_raster_too_big_for_uint16_labels_keeps_int32():
    closed = np.zeros((600, 600), np.uint8)
    closed[::2, ::2] = 1  # (300 * 300) separate pixels: more labels than uint16 holds
    count, labels = _components(closed)
    assert labels.dtype == np.int32
    assert count == 300 * 300 + 1


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40), spread=st.floats(2.0, 30.0))
def test_outlines_match_a_scene_with_a_far_decoy(seed, n, spread):
    """The one-group shortcuts (occupied by countNonZero, one edge, no ranking) against the
    general path: the same raster with a lone far disc (two groups or more)."""
    rng = np.random.default_rng(seed)
    pile = rng.uniform(0.0, 2.0 if n < 4 else spread, (n, 2))
    decoy = pile.max(axis=0) + 40.0
    mask, origin = rasterise_discs(np.vstack([pile, decoy]), 1.0, 1.0 / 6.0)
    px = (np.vstack([pile, decoy]) - origin) * 6.0
    alone = mask.copy()
    u, v = np.rint(px[-1]).astype(int)
    alone[v - 8 : v + 9, u - 8 : u + 9] = 0  # the decoy's disc (radius 6 px) erased
    one = outline_groups(alone, px[:-1], 6.0)
    many = [o for o in outline_groups(mask, px, 6.0) if n not in o.members.tolist()]
    assert len(one) == len(many)
    for a, b in zip(one, many, strict=True):
        assert np.array_equal(a.members, b.members)
        assert a.occupied_px == b.occupied_px
        assert np.array_equal(a.contour, b.contour)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 30), spread=st.floats(2.0, 20.0))
def test_one_contour_edge_is_the_batch_edge(seed, n, spread):
    mask, _, r = _pile(seed, n, spread)
    found, _ = cv2.findContours(closing_bits(mask, r), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    big = [raw for raw in found if len(raw) >= 5]
    tiny = np.array([[[0, 0]]], np.int32)  # a second contour sends edges down the batch path
    for raw in big:
        for reverse in (False, True):
            c = raw[::-1].copy() if reverse else raw
            (alone, alone32), (batch, batch32) = edges([c], (3, 8))[0], edges([c, tiny], (3, 8))[0]
            assert np.array_equal(alone, batch)
            assert np.array_equal(alone32, batch32)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(3, 400), harmonics=st.integers(1, 12))
def test_trusted_fit_is_the_checked_contour(seed, m, harmonics):
    rng = np.random.default_rng(seed)
    angle = np.sort(rng.uniform(0.0, 2.0 * np.pi, m))
    radius = rng.uniform(0.5, 2.0, m)
    contour = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)]) * 1e-2
    fc = fit_fourier(contour, harmonics)
    checked = FourierContour(fc.coefficients, fc.harmonics)
    assert np.array_equal(fc.coefficients, checked.coefficients)
    assert not fc.coefficients.flags.writeable
    assert fc.area == checked.area
    dense = checked.sample(max(256, 32 * harmonics))  # sample_uniform's dense curve
    assert np.array_equal(fc.sample_uniform(64), resample_closed(dense, 64))


@settings(max_examples=60)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 200))
def test_spread_is_the_mean_norm(seed, n):
    rng = np.random.default_rng(seed)
    points = rng.normal(0.0, rng.uniform(1e-3, 1e3), (n, 2)) + rng.uniform(-1e3, 1e3, 2)
    spread = float(np.mean(np.linalg.norm(points - points.mean(axis=0), axis=1)))
    beta = np.pi * (0.8 * spread) ** 2
    got = cohesion_metric(points, beta, 0.5 * beta)
    assert got.regularity == np.sqrt(beta / np.pi) / spread
    assert got.density == 0.5


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 40),
    spread=st.floats(2.0, 60.0),
    twins=st.booleans(),
)
def test_outlines_without_occupied_areas_are_the_same_outlines(seed, n, spread, twins):
    """``occupied=False`` (the sim-state path) gives the same polygons, members and order;
    its areas are the general ones where groups tie in size (then they rank), else NaN.
    ``twins`` adds a far copy of the pile, so every group has a same-sized twin."""
    mask, centres, r = _pile(seed, n, spread)
    if twins:
        shift = mask.shape[1] + 12
        wide = np.zeros((mask.shape[0], 2 * mask.shape[1] + 12), np.uint8)
        wide[:, : mask.shape[1]] = mask
        wide[:, shift:] = mask
        mask, centres = wide, np.vstack([centres, centres + [shift, 0.0]])
    full = outline_groups(mask, centres, r)
    lean = outline_groups(mask, centres, r, occupied=False)
    assert len(full) == len(lean)
    sizes = [o.members.size for o in full]
    tied = len(set(sizes)) < len(sizes)
    for a, b in zip(full, lean, strict=True):
        assert np.array_equal(a.contour, b.contour)
        assert np.array_equal(a.members, b.members)
        assert b.occupied_px == a.occupied_px if tied else np.isnan(b.occupied_px)
