"""Edge keep-off of the herd segments (planner.strategies.edges), against closed-form
geometry and a brute-force search over shifts."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidInput
from planner.strategies.edges import (
    EDGE_MARGIN_M,
    free_edges,
    keep_off_edges,
)
from planner.stroke.rules import free_edge_clearance
from planner.workspace import default_workspace

WS = default_workspace()
HALF = WS.tool_length_m / 2
REACH = HALF - WS.particle_radius_m
YMAX = WS.table_y[1]


def ends(point, heading):
    n = np.array([-math.sin(heading), math.cos(heading)]) * HALF
    return point + n, point - n


def clearance(point, heading, square_too=True):
    """Independent: distance of the bar's two ends to the back and side edges (without
    ``square_too``, only the edges the bar is not within 15 degrees of square to)."""
    c, s = abs(math.cos(heading)), abs(math.sin(heading))
    lim = math.sin(math.radians(15.0))
    # the bar runs along (-sin h, cos h): its y-extent is cos h, its x-extent sin h
    back = square_too or s >= lim
    sides = square_too or c >= lim
    vals = [np.inf]
    for e in ends(point, heading):
        if back:
            vals.append(e[0] - WS.table_x[0])
        if sides:
            vals.extend([e[1] - WS.table_y[0], YMAX - e[1]])
    return min(vals)


def test_free_edges_are_back_and_sides():
    inside = np.array([0.0, 0.0])
    assert all(u @ inside > c for u, c in free_edges(WS))
    assert {round(c, 6) for _, c in free_edges(WS)} == {-0.36, -0.28}


@pytest.mark.parametrize(("y", "shift"), [(0.24, -0.035), (0.205, 0.0), (0.25, -REACH)])
def test_run_along_the_left_edge_is_shifted_in_closed_form(y, shift):
    # heading +x: the bar lies along y, its left end at y + 0.05; kept at ymax - 0.025 when
    # the reach (half the bar less a radius) allows
    path = np.array([[-0.2, y], [-0.1, y]])
    out = keep_off_edges(path, WS)
    assert out[:, 0] == pytest.approx(path[:, 0])
    assert out[:, 1] == pytest.approx(path[:, 1] + shift, abs=1e-9)


@pytest.mark.parametrize("tilt_deg", [0.0, 14.0])
def test_bar_square_to_the_edge_is_left_alone(tilt_deg):
    # heading -y (and within 15 degrees of it) at the left edge: the bar lies along it,
    # pushing away from it (a candy fetched from the edge side)
    h = -math.pi / 2 + math.radians(tilt_deg)
    a = np.array([0.0, 0.275])
    path = np.array([a, a + 0.1 * np.array([math.cos(h), math.sin(h)])])
    assert np.array_equal(keep_off_edges(path, WS), path)


def test_back_edge_run_is_not_shifted_for_a_slight_tilt():
    # recorded: a herd from the back edge heading +x (0.02 rad) was shifted the bar's whole
    # reach sideways for a 1 mm gain before the square rule
    path = np.array([[-0.353, 0.0], [-0.158, 0.004]])
    assert np.array_equal(keep_off_edges(path, WS), path)


def test_recorded_500_candy_herd_is_kept_off_the_left_edge():
    # development seed 0, 500 candies, arms, action 5 on main: this herd's bar end reached
    # y 0.286 (beyond the edge at 0.28) and three candies went over the left edge
    path = np.array([[-0.198, 0.242], [-0.053, 0.163]])
    h = math.atan2(*(path[1] - path[0])[::-1])
    assert clearance(path[0], h) < 0
    out = keep_off_edges(path, WS)
    assert min(clearance(q, h) for q in out) == pytest.approx(EDGE_MARGIN_M, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-0.35, 0.19),
    y=st.floats(-0.275, 0.275),
    heading=st.floats(-math.pi, math.pi),
    length=st.floats(0.01, 0.15),
    margin=st.floats(0.0, 0.04),
)
def test_keep_off_edges_properties(x, y, heading, length, margin):
    a = np.array([x, y])
    path = np.array([a, a + length * np.array([math.cos(heading), math.sin(heading)])])
    out = keep_off_edges(path, WS, margin)
    moved = out - path
    n = np.array([-math.sin(heading), math.cos(heading)])
    s = float(moved[0] @ n)
    assert np.allclose(moved, s * n, atol=1e-12)  # one shift, along the crossbar only
    assert abs(s) <= REACH + 1e-12  # the first point stays under the bar
    assert min(clearance(q, heading) for q in out) == pytest.approx(
        min(free_edge_clearance(q, heading, WS) for q in out)
    )
    before = min(clearance(q, heading, False) for q in path)
    after = min(clearance(q, heading, False) for q in out)
    if before >= margin:
        assert s == 0.0  # a clear segment stays put
    elif after < margin - 1e-9:
        # no shift within reach keeps the margin (brute force), and it did not get worse
        grid = np.linspace(-REACH, REACH, 401)
        best = max(min(clearance(q + g * n, heading, False) for q in path) for g in grid)
        assert best < margin + 1e-3
        assert after >= before - 1e-9


def test_bad_input():
    with pytest.raises(InvalidInput):
        keep_off_edges(np.array([[0.0, 0.0]]), WS)
    with pytest.raises(InvalidInput):
        keep_off_edges(np.array([[0.0, 0.0], [0.1, np.nan]]), WS)
    with pytest.raises(InvalidInput):
        keep_off_edges(np.array([[0.0, 0.0], [0.1, 0.0]]), WS, -0.01)


def hex_pile(cx, cy, radius, gap=0.0135):
    """Touching candies on a hexagonal lattice within ``radius`` of (cx, cy), metres."""
    pts = [
        (cx + gap * (i + 0.5 * (j % 2)), cy + gap * j * math.sqrt(3) / 2)
        for i in range(-20, 21)
        for j in range(-20, 21)
    ]
    pts = np.array(pts)
    return pts[np.linalg.norm(pts - [cx, cy], axis=1) <= radius]


@pytest.fixture(scope="module")
def refiner():
    from planner.mpc import MPCRefiner, MPCSettings

    return MPCRefiner(MPCSettings(deadline_s=30.0))  # generous: the machine is shared


@pytest.mark.parametrize("margin", [0.0, EDGE_MARGIN_M])
def test_herd_of_a_pile_by_the_left_edge(refiner, margin):
    # 37 candies 2.5 cm from the left edge: the paper's herd from the farthest point runs the
    # crossbar's end over the edge (the 500-candy losses); with the keep-off it stays inside
    from planner.action_tree import TreeSettings
    from planner.scene import scene_from_particles
    from planner.strategies.base import MotionRequest, StrategyContext
    from planner.strategies.herd import HerdStrategy

    scene = scene_from_particles(hex_pile(-0.15, 0.21, 0.045), WS.particle_radius_m)
    group = max(scene.groups, key=lambda g: g.particles.shape[0])
    ctx = StrategyContext(WS, refiner, TreeSettings(max_spacing_m=0.1), {"edge_margin_m": margin})
    motion = HerdStrategy(ctx).plan(MotionRequest("herd", "left", scene, group))
    assert motion.kind == "herd" and motion.refined.status == "optimal"
    worst = min(
        clearance(p, h) for p, h in zip(np.asarray(motion.path), motion.headings, strict=True)
    )
    if margin == 0:
        assert worst < 0  # over the edge
    else:
        assert worst > margin - 0.005  # the MPC tracks the shifted segment within 5 mm


def test_push_path_moves_its_start_and_keeps_the_gate_run():
    # recorded: development seed 0, 500 candies, action 15 on main: a push from a candy at
    # the left edge, its bar's end at y 0.30; three candies went over the left edge
    gate = WS.gate
    path = np.array([[0.045, 0.275], [0.12, 0.02], gate - [0.05, 0.0], gate, gate + [0.025, 0.0]])
    out = keep_off_edges(path, WS)
    assert np.array_equal(out[2:], path[2:])  # the run through the opening stays on the axis
    h0 = math.atan2(*(path[1] - path[0])[::-1])
    assert clearance(path[0], h0) < 0 < clearance(out[0], h0)
    n0 = np.array([-math.sin(h0), math.cos(h0)])
    assert abs(float((out[0] - path[0]) @ n0)) == pytest.approx(REACH)  # as far as allowed


def _blocked_retreat(path, h):
    """Particles on the retreat line behind ``path[0]`` every 5 mm: no touch-down clears."""
    back = -np.array([math.cos(h), math.sin(h)])
    return np.array([path[0] + k * 0.005 * back for k in range(0, 30)])


def test_touchdown_retreat_stops_at_the_edge_margin():
    from planner.stroke.rules import clear_touchdown, free_edge_clearance

    h = -math.pi / 4  # moving +x -y: the retreat goes -x +y, toward the left edge
    path = np.array([[0.0, 0.2], [0.05, 0.15]])
    heads = np.array([h, h])
    parts = _blocked_retreat(path, h)
    back = -np.array([math.cos(h), math.sin(h)])
    free, _ = clear_touchdown(path, heads, parts, WS, 0.015)
    kept, _ = clear_touchdown(path, heads, parts, WS, 0.015, EDGE_MARGIN_M)
    # closed form: the bar lowered 15 mm behind the start has its end at the edge's margin
    # after 0.0196 / sin(45 deg) - 0.015 = 12.7 mm of retreat: two 5 mm steps
    assert kept[0] == pytest.approx(path[0] + 0.010 * back)
    assert free_edge_clearance(kept[0] + 0.015 * back, h, WS) >= EDGE_MARGIN_M
    assert free_edge_clearance(free[0] + 0.015 * back, h, WS) < EDGE_MARGIN_M  # main's


@pytest.mark.parametrize("h", [0.0, math.pi / 4])
def test_touchdown_retreat_along_or_away_from_the_edge_is_unchanged(h):
    from planner.stroke.rules import clear_touchdown

    path = np.array([[0.0, 0.2], [0.0, 0.2]]) + [[0, 0], [0.05 * math.cos(h), 0.05 * math.sin(h)]]
    heads = np.array([h, h])
    parts = _blocked_retreat(path, h)
    free, _ = clear_touchdown(path, heads, parts, WS, 0.015)
    kept, _ = clear_touchdown(path, heads, parts, WS, 0.015, EDGE_MARGIN_M)
    assert np.array_equal(free, kept)
