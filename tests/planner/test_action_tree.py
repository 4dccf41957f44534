"""Action tree: farthest points, centroid levels, the gate-rooted graph and its shortest paths.

Expected numbers come from closed forms (triangle centroids, hand-placed particles) and from
networkx's own Dijkstra as an independent search.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.action_tree import (
    GATE,
    TreeSettings,
    build_action_tree,
    candidate_trajectories,
    farthest_points,
    herd_segment,
    push_segment,
)
from planner.errors import InvalidInput, NoParticlesFound

GATE_XY = np.array([0.20, 0.0])


def ring(n: int, radius: float, centre=(-0.1, 0.0)) -> np.ndarray:
    t = np.arange(n) * 2 * math.pi / n
    return np.column_stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)])


def five_points() -> np.ndarray:
    return np.array([[-0.2, 0.1], [-0.22, 0.04], [-0.23, -0.02], [-0.21, -0.08], [-0.18, -0.13]])


# --- farthest points ------------------------------------------------------------------------


def test_low_cohesion_picks_the_particle_farthest_from_the_centroid():
    pts = np.vstack([ring(24, 0.03), [[-0.1, 0.09]]])  # one stray particle above the ring
    centre = np.array([-0.1, 0.0])
    out = farthest_points(pts, centre, cohesiveness=0.2, gate=GATE_XY)
    assert any(np.allclose(p, [-0.1, 0.09]) for p in out)


def test_high_cohesion_picks_the_particle_farthest_from_the_gate():
    pts = ring(36, 0.05)
    out = farthest_points(pts, [-0.1, 0.0], cohesiveness=0.9, gate=GATE_XY)
    far = pts[np.argmax(np.linalg.norm(pts - GATE_XY, axis=1))]
    assert any(np.allclose(p, far) for p in out)
    # the chosen points sit on the side away from the gate
    assert np.all(out[:, 0] < -0.1 + 1e-12)


def test_default_k_is_five_and_points_are_particles():
    pts = ring(40, 0.06)
    out = farthest_points(pts, [-0.1, 0.0], 0.9, GATE_XY)
    assert out.shape == (5, 2)
    for p in out:
        assert np.min(np.linalg.norm(pts - p, axis=1)) < 1e-12


@settings(max_examples=40)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(1, 60),
    cohesiveness=st.floats(0, 1),
    spacing=st.floats(0.01, 0.2),
    k=st.integers(1, 8),
)
def test_spacing_count_and_contour_order(seed, n, cohesiveness, spacing, k):
    rng = np.random.default_rng(seed)
    pts = rng.normal([-0.12, 0.0], 0.05, size=(n, 2))
    centre = pts.mean(axis=0)
    try:
        out = farthest_points(pts, centre, cohesiveness, GATE_XY, TreeSettings(k, 0.5, spacing))
    except InvalidInput as exc:  # only when the gate falls inside the group's hull
        assert "inside" in str(exc)
        return
    assert 1 <= out.shape[0] <= min(k, n)
    gaps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert np.all(gaps < spacing)
    assert np.all(gaps > 0)
    # ordered counter-clockwise about the centroid: unwrapped angles strictly increase
    ang = np.unwrap(np.arctan2(out[:, 1] - centre[1], out[:, 0] - centre[0]))
    assert np.all(np.diff(ang) > 0)
    assert ang[-1] - ang[0] < 2 * math.pi


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_tiny_groups_give_fewer_points_and_a_tree(n):
    pts = five_points()[:n]
    out = farthest_points(pts, pts.mean(axis=0), 0.9, GATE_XY)
    assert 1 <= out.shape[0] <= n
    tree = build_action_tree(out, GATE_XY)
    for traj in candidate_trajectories(tree):
        assert np.allclose(traj[-1], GATE_XY)


def test_duplicate_particles_are_not_chosen_twice():
    pts = np.vstack([five_points(), five_points()])
    out = farthest_points(pts, pts.mean(axis=0), 0.9, GATE_XY)
    d = np.linalg.norm(out[:, None] - out[None], axis=2) + np.eye(out.shape[0])
    assert np.all(d > 1e-9)


# --- levels and graph ------------------------------------------------------------------------


@pytest.mark.parametrize("k", [3, 4, 5, 6, 8])
def test_k_points_give_k_minus_2_levels_of_decreasing_size(k):
    pts = ring(k + 3, 0.08)[:k]  # an open arc
    tree = build_action_tree(pts, GATE_XY)
    assert len(tree.levels) == k - 2
    assert [lev.shape[0] for lev in tree.levels] == list(range(k - 1, 1, -1))


def test_small_k_levels():
    assert len(build_action_tree(five_points()[:2], GATE_XY).levels) == 1
    assert build_action_tree(five_points()[:1], GATE_XY).levels == ()


def test_centroids_are_triangle_centroids():
    P = five_points()
    tree = build_action_tree(P, GATE_XY)
    for j in range(4):
        tri = np.array([P[j], P[j + 1], GATE_XY])
        assert np.allclose(tree.levels[0][j], tri.mean(axis=0))
    for i in range(1, len(tree.levels)):
        prev = tree.levels[i - 1]
        for j, c in enumerate(tree.levels[i]):
            assert np.allclose(c, (prev[j] + prev[j + 1] + GATE_XY) / 3)


@settings(max_examples=40)
@given(seed=st.integers(0, 10_000), k=st.integers(2, 8))
def test_each_level_strictly_closer_to_the_gate(seed, k):
    rng = np.random.default_rng(seed)
    P = rng.uniform([-0.35, -0.25], [0.1, 0.25], size=(k, 2))
    tree = build_action_tree(P, GATE_XY)
    prev = np.linalg.norm(P - GATE_XY, axis=1).max()
    for lev in tree.levels:
        cur = np.linalg.norm(lev - GATE_XY, axis=1).max()
        assert cur < prev
        assert cur <= 2 / 3 * prev + 1e-12  # |(a + b - 2g) / 3| <= 2/3 max(|a-g|, |b-g|)
        prev = cur


def test_graph_structure():
    tree = build_action_tree(five_points(), GATE_XY)
    G = tree.graph
    assert isinstance(G, nx.DiGraph)
    assert G.number_of_nodes() == 5 + 4 + 3 + 2 + 1
    assert nx.is_directed_acyclic_graph(G)
    assert G.out_degree(GATE) == 0
    assert set(G.predecessors(GATE)) == {("C", 2, 0), ("C", 2, 1)}
    assert set(G.successors(("P", 0))) == {("C", 0, 0)}
    assert set(G.successors(("P", 2))) == {("C", 0, 1), ("C", 0, 2)}
    for u, v, data in G.edges(data=True):
        assert data["weight"] == pytest.approx(
            float(np.linalg.norm(G.nodes[u]["xy"] - G.nodes[v]["xy"]))
        )


@settings(max_examples=30)
@given(seed=st.integers(0, 10_000), k=st.integers(1, 7))
def test_candidates_run_from_each_point_to_the_gate_and_are_shortest(seed, k):
    rng = np.random.default_rng(seed)
    P = rng.uniform([-0.35, -0.25], [0.1, 0.25], size=(k, 2))
    tree = build_action_tree(P, GATE_XY)
    cands = candidate_trajectories(tree)
    assert len(cands) == k
    for j, traj in enumerate(cands):
        assert np.allclose(traj[0], P[j])
        assert np.allclose(traj[-1], GATE_XY)
        assert traj.shape[0] == len(tree.levels) + 2
        length = float(np.sum(np.linalg.norm(np.diff(traj, axis=0), axis=1)))
        ref = nx.dijkstra_path_length(tree.graph, ("P", j), GATE)
        assert length == pytest.approx(ref, rel=1e-12, abs=1e-15)


def test_same_input_same_output():
    P = five_points()
    a = candidate_trajectories(build_action_tree(P, GATE_XY))
    b = candidate_trajectories(build_action_tree(P.copy(), GATE_XY.copy()))
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    pts = ring(30, 0.05)
    assert np.array_equal(
        farthest_points(pts, [-0.1, 0], 0.3, GATE_XY), farthest_points(pts, [-0.1, 0], 0.3, GATE_XY)
    )


def test_caller_arrays_untouched():
    P = five_points()
    before = P.copy()
    build_action_tree(P, GATE_XY)
    farthest_points(P, P.mean(axis=0), 0.2, GATE_XY)
    assert np.array_equal(P, before)


# --- segments ---------------------------------------------------------------------------------


def test_herd_and_push_segments():
    traj = candidate_trajectories(build_action_tree(five_points(), GATE_XY))[0]
    assert np.array_equal(herd_segment(traj), traj[:2])
    assert np.array_equal(herd_segment(traj, 2), traj[2:4])
    push = push_segment(traj, overshoot_m=0.03, direction=(1.0, 0.0))
    assert np.array_equal(push[:-1], traj)
    assert np.allclose(push[-1], GATE_XY + [0.03, 0.0])
    assert np.array_equal(push_segment(traj), traj)
    with pytest.raises(InvalidInput):
        herd_segment(traj, traj.shape[0] - 1)
    with pytest.raises(InvalidInput):
        push_segment(traj, overshoot_m=-1.0)
    with pytest.raises(InvalidInput):
        push_segment(traj, overshoot_m=0.01, direction=(0.0, 0.0))


# --- bad input ----------------------------------------------------------------------------------


def test_bad_input_raises_specific_errors():
    pts = ring(20, 0.05)
    with pytest.raises(InvalidInput, match="NaN"):
        farthest_points(np.vstack([pts, [[np.nan, 0]]]), [-0.1, 0], 0.5, GATE_XY)
    with pytest.raises(InvalidInput, match="gate"):
        farthest_points(pts, [-0.1, 0], 0.5, gate=[np.inf, 0])
    with pytest.raises(InvalidInput, match="inside"):
        farthest_points(pts, [-0.1, 0], 0.5, gate=[-0.1, 0.0])
    with pytest.raises(InvalidInput, match="inside"):
        square = np.array([[-0.2, -0.1], [0.3, -0.1], [0.3, 0.1], [-0.2, 0.1]])
        farthest_points(pts, [-0.1, 0], 0.5, GATE_XY, contour=square)
    with pytest.raises(InvalidInput, match="tool_length"):
        farthest_points(pts, [-0.1, 0], 0.5, GATE_XY, tool_length_m=0.0)
    with pytest.raises(InvalidInput, match="cohesiveness"):
        farthest_points(pts, [-0.1, 0], 1.5, GATE_XY)
    with pytest.raises(NoParticlesFound):
        farthest_points(np.zeros((0, 2)), [-0.1, 0], 0.5, GATE_XY)
    with pytest.raises(InvalidInput, match="coincide"):
        build_action_tree([[-0.1, 0.0], [-0.1, 0.0], [-0.2, 0.1]], GATE_XY)
    with pytest.raises(InvalidInput, match="gate"):
        build_action_tree([[-0.1, 0.0], GATE_XY], GATE_XY)
    with pytest.raises(InvalidInput, match="shape"):
        build_action_tree(np.zeros((3, 3)), GATE_XY)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(InvalidInput, match="k must"):
            TreeSettings(k=bad)
    with pytest.raises(InvalidInput):
        TreeSettings(cohesion_threshold=float("nan"))
    with pytest.raises(InvalidInput):
        TreeSettings(max_spacing_m=0.0)
