"""Group outlines on a raster: linked pairs by brute force, raster-placement invariance."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.outline import link_pairs, outline_groups, rasterise_discs


def brute_pairs(centres: np.ndarray, radius: float) -> set[tuple[int, int]]:
    """Pairs i < j with centre distance < 4 r, by plain pairwise differences."""
    n = centres.shape[0]
    return {
        (i, j)
        for i in range(n)
        for j in range(i + 1, n)
        if np.hypot(*(centres[i] - centres[j])) < 4.0 * radius
    }


@settings(max_examples=40)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 700),
    extent=st.floats(1.0, 400.0),
    radius=st.floats(0.05, 8.0),
)
def test_link_pairs_are_the_pairs_closer_than_four_radii(seed, n, extent, radius):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0.0, extent, (n, 2)) + rng.uniform(-1e3, 1e3, 2)
    pairs = link_pairs(centres, radius)
    assert pairs.dtype.kind == "i" and pairs.shape[1] == 2
    assert np.all(pairs[:, 0] < pairs[:, 1])
    codes = pairs[:, 0] * n + pairs[:, 1]
    assert np.all(np.diff(codes) > 0)  # sorted by i, then j, no repeats
    got = {tuple(p) for p in pairs.tolist()}
    want = brute_pairs(centres, radius)
    # the two formulas round differently: only pairs within rounding of 4 r may differ
    d = {p: np.hypot(*(centres[p[0]] - centres[p[1]])) for p in got ^ want}
    assert all(abs(v - 4.0 * radius) < 1e-9 * (4.0 * radius + extent) for v in d.values())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_outlines_do_not_depend_on_where_the_raster_ends(seed):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0.0, 0.12, (60, 2))
    mask, origin = rasterise_discs(centres, 0.006, 0.001)
    px = (centres - origin) / 0.001
    base = outline_groups(mask, px, 6.0, simplify_px=0.0)  # exact edges: no float32 step
    for top, left in ((5, 0), (0, 7), (13, 21)):  # a wider raster, odd offsets included
        wide = np.zeros((mask.shape[0] + top + 4, mask.shape[1] + left + 9), np.uint8)
        wide[top : top + mask.shape[0], left : left + mask.shape[1]] = mask
        moved = outline_groups(wide, px + [left, top], 6.0, simplify_px=0.0)
        assert len(moved) == len(base)
        for a, b in zip(base, moved, strict=True):
            np.testing.assert_array_equal(a.members, b.members)
            assert a.occupied_px == b.occupied_px
            np.testing.assert_allclose(b.contour - [left, top], a.contour, atol=1e-9)


def test_outlines_partition_the_particles():
    rng = np.random.default_rng(7)
    centres = rng.uniform(0.0, 0.2, (150, 2))
    mask, origin = rasterise_discs(centres, 0.005, 0.001)
    outlines = outline_groups(mask, (centres - origin) / 0.001, 5.0)
    members = np.sort(np.concatenate([o.members for o in outlines]))
    np.testing.assert_array_equal(members, np.arange(150))
    sizes = [o.members.size for o in outlines]
    assert sizes == sorted(sizes, reverse=True)
    assert sum(o.occupied_px for o in outlines) == np.count_nonzero(mask)


@pytest.mark.parametrize("seed", [0, 3, 4])
def test_simplified_polygons_and_order_match_the_per_outline_reference(seed):
    # reference: Douglas-Peucker of each exact edge on its own (float32, as approxPolyDP
    # takes it), outlines ordered by sorted() on (-particles, -occupied pixels, leftmost x)
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0.0, 0.3, (90, 2))
    mask, origin = rasterise_discs(centres, 0.005, 0.001)
    px = (centres - origin) / 0.001
    exact = outline_groups(mask, px, 5.0, simplify_px=0.0)
    got = outline_groups(mask, px, 5.0)

    def simplified(edge):
        approx = cv2.approxPolyDP(edge.astype(np.float32).reshape(-1, 1, 2), 0.25, True)
        return approx.reshape(-1, 2).astype(float) if approx.shape[0] >= 3 else edge

    want = sorted(
        ((simplified(o.contour), o) for o in exact),
        key=lambda t: (-t[1].members.size, -t[1].occupied_px, t[0][:, 0].min()),
    )
    assert len(got) == len(want) > 3
    ties = [(o.members.size, o.occupied_px) for o in got]
    assert len(set(ties)) < len(ties)  # the leftmost-first tie-break is exercised
    for g, (contour, o) in zip(got, want, strict=True):
        np.testing.assert_array_equal(g.contour, contour)
        np.testing.assert_array_equal(g.members, o.members)
        assert g.occupied_px == o.occupied_px
