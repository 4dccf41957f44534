"""Scenario layouts: inside the table before the gate, never overlapping, seeded."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.workspace import PARTICLE_RANGE, default_workspace
from twin.errors import InvalidOption
from twin.scenarios import FREE_EDGE_MARGIN_M, LAYOUTS, SPACING_FACTOR, _lattice, make_layout

WS = default_workspace()
R = WS.particle_radius_m


def groups(centres: np.ndarray, gap: float) -> list[set[int]]:
    """Connected components of particles whose edges are closer than ``gap`` (networkx)."""
    g = nx.Graph()
    g.add_nodes_from(range(len(centres)))
    d = np.linalg.norm(centres[:, None] - centres[None], axis=-1)
    i, j = np.nonzero(np.triu(d < 2 * R + gap, 1))
    g.add_edges_from(zip(i.tolist(), j.tolist(), strict=True))
    return list(nx.connected_components(g))


@settings(max_examples=25)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(*PARTICLE_RANGE),
    layout=st.sampled_from(LAYOUTS),
)
def test_layouts_fit_on_the_table_without_overlap(seed, n, layout):
    pts = make_layout(np.random.default_rng(seed), n, layout, WS)
    assert pts.shape == (n, 2)
    # whole discs on the table, and in front of the gate wall (x < gate - half wall - r)
    assert np.all(pts[:, 0] - R >= WS.table_x[0])
    assert np.all(pts[:, 0] + R <= WS.gate_x - WS.wall_thickness_m / 2)
    assert np.all(np.abs(pts[:, 1]) + R <= WS.table_y[1])
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(n)
    assert d.min() >= 2 * R - 1e-12


@pytest.mark.parametrize("layout", LAYOUTS)
def test_same_seed_same_layout(layout):
    a = make_layout(np.random.default_rng(5), 140, layout, WS)
    b = make_layout(np.random.default_rng(5), 140, layout, WS)
    c = make_layout(np.random.default_rng(6), 140, layout, WS)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_blob_is_one_group_and_subgroups_are_several():
    for seed in range(5):
        blob = make_layout(np.random.default_rng(seed), 140, "blob", WS)
        sizes = sorted(len(g) for g in groups(blob, 2 * R))
        assert sizes[-1] >= 0.9 * 140  # one main group (a few strays at the ragged edge)
        sub = make_layout(np.random.default_rng(seed), 140, "subgroups", WS)
        big = [g for g in groups(sub, 2 * R) if len(g) >= 10]
        assert len(big) >= 2


def test_string_is_elongated_and_blob_is_not():
    def aspect(p):
        ev = np.linalg.eigvalsh(np.cov(p.T))
        return np.sqrt(ev[1] / ev[0])

    strings = [aspect(make_layout(np.random.default_rng(s), 140, "string", WS)) for s in range(5)]
    blobs = [aspect(make_layout(np.random.default_rng(s), 140, "blob", WS)) for s in range(5)]
    assert np.median(strings) > 2.5
    assert np.median(blobs) < 2.0


def test_near_wall_touches_an_edge_or_wall():
    for seed in range(6):
        p = make_layout(np.random.default_rng(seed), 140, "near_wall", WS)
        gaps = [
            p[:, 0].min() - R - WS.table_x[0],
            WS.gate_x - WS.wall_thickness_m / 2 - (p[:, 0].max() + R),
            p[:, 1].min() - R - WS.table_y[0],
            WS.table_y[1] - (p[:, 1].max() + R),
        ]
        assert min(gaps) < FREE_EDGE_MARGIN_M + 0.01  # pressed against the start region's edge


@pytest.mark.parametrize(
    ("n", "layout", "match"),
    [
        (0, "blob", "positive"),
        (-3, "blob", "positive"),
        (2.5, "blob", "positive"),
        (True, "blob", "positive"),
        (100000, "blob", "at most"),
        (1300, "blob", "at most"),
        (100, "spiral", "layout"),
    ],
)
def test_bad_arguments_are_rejected(n, layout, match):
    with pytest.raises(InvalidOption, match=match):
        make_layout(np.random.default_rng(0), n, layout, WS)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_the_largest_pile_fits_and_smaller_piles_keep_their_layouts(layout):
    # the dense lattice is only used above the sparse lattice's capacity
    n = PARTICLE_RANGE[1]
    pts = make_layout(np.random.default_rng(11), n, layout, WS)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert pts.shape == (n, 2) and d.min() >= 2 * R
    a = make_layout(np.random.default_rng(11), 140, layout, WS)
    rng = np.random.default_rng(11)
    sites, s = _lattice(rng, WS)
    assert s == pytest.approx(2 * R * SPACING_FACTOR)
    rows = {tuple(p) for p in sites.tolist()}
    assert all(tuple(p) in rows for p in a.tolist())  # 140 are sites of the sparse lattice
