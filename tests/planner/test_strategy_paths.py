"""Path helpers of the strategies, checked against independent geometry (shapely)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString

from planner.action_tree import TreeSettings
from planner.mpc import MPCRefiner, MPCSettings
from planner.scene import scene_from_particles
from planner.strategies.base import StrategyContext
from planner.strategies.paths import sweep_to_gate
from planner.stroke import plan_stroke
from planner.stroke.rules import (
    SWEEP_SLACK_M,
    SWEEP_STEP_M,
    clear_touchdown,
    clip_to_reach,
    densify,
    keep_crossbar_clear,
    keep_sweep_clear,
    path_headings,
)
from planner.workspace import default_workspace

WS = default_workspace()
R = WS.particle_radius_m


def crossbar(point, heading, length=WS.tool_length_m):
    n = np.array([-np.sin(heading), np.cos(heading)]) * length / 2
    return LineString([point - n, point + n])


def shapely_clearance(point, heading):
    bar = crossbar(point, heading)
    return min(bar.distance(LineString(w)) for w in WS.walls)


@settings(max_examples=60)
@given(
    x=st.floats(0.05, 0.19),
    y=st.floats(-0.25, 0.25),
    heading=st.floats(-np.pi, np.pi),
)
def test_keep_crossbar_clear_moves_the_bar_off_the_walls(x, y, heading):
    path = np.array([[x, y]])
    out = keep_crossbar_clear(path, np.array([heading]), WS.walls, WS.tool_length_m, 0.007)
    if shapely_clearance(path[0], heading) >= 0.007:
        assert np.array_equal(out, path)  # clear points stay put
    else:
        moved = out[0] - path[0]
        along = np.array([-np.sin(heading), np.cos(heading)])
        assert abs(moved[0] * along[1] - moved[1] * along[0]) < 1e-12  # along the crossbar only
        if not np.array_equal(out, path):
            assert shapely_clearance(out[0], heading) >= 0.007 - 1e-9


def swept_clearance(path, headings, step=0.0005):
    """Least shapely clearance of the crossbar moved straight between consecutive points, the
    heading switching halfway (as the executors and the robot's guard move it)."""
    worst = np.inf
    for i in range(path.shape[0] - 1):
        a, b = path[i], path[i + 1]
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        for t in np.linspace(0, 1, n + 1):
            h = headings[i] if t < 0.5 else headings[i + 1]
            worst = min(worst, shapely_clearance(a + t * (b - a), h))
    return worst


@settings(max_examples=120, deadline=None)
@given(x=st.floats(0.10, 0.17), y0=st.floats(0.12, 0.20), heading=st.floats(-2.2, -1.4))
def test_the_swept_crossbar_stays_off_the_walls_between_points(x, y0, heading):
    """A push sliding past a gate wall's end: each point shifted clear (keep_crossbar_clear)
    can still have the bar cut the wall's end between two points; with keep_sweep_clear the
    straight sweep between every pair of points keeps (clearance - slack)."""
    path = densify(np.array([[x, y0], [x, -0.02]]), 0.01)
    headings = np.full(path.shape[0], heading)
    shifted = keep_crossbar_clear(path, headings, WS.walls, WS.tool_length_m, 0.007)
    out, heads = keep_sweep_clear(shifted, headings, WS.walls, WS.tool_length_m, 0.007)
    assert out.shape[0] >= path.shape[0] and heads.shape == (out.shape[0],)
    points_clear = all(shapely_clearance(p, heading) >= 0.007 - 1e-9 for p in shifted)
    if points_clear:  # between the rule's samples the bar is at most half a step from one
        swept = swept_clearance(out, heads)
        assert swept >= 0.007 - SWEEP_SLACK_M - SWEEP_STEP_M / 2 - 1e-9
        assert swept > WS.wall_thickness_m / 2  # what the robot's guard requires
    for p in shifted:  # every original point is kept, in order
        assert np.min(np.linalg.norm(out - p, axis=1)) < 1e-12


def test_the_demo_push_that_cut_a_wall_end_is_swept_clear():
    """Seed 0's 23rd action (the dry run's guard refused it: the crossbar's end cut the left
    wall's end by 0.8 mm between two shifted points) now sweeps clear."""
    shifted = np.array(  # the planned slide (table frame, m), as the dry run's report had it
        [[0.1437, 0.1698], [0.1439, 0.1599], [0.1442, 0.1499], [0.1419, 0.1405],
         [0.1422, 0.1306], [0.1424, 0.1206], [0.1426, 0.1107], [0.1428, 0.1007],
         [0.1431, 0.0908], [0.1676, 0.0751], [0.1654, 0.0657], [0.1632, 0.0563]]
    )  # fmt: skip
    headings = np.full(shifted.shape[0], -1.8016)
    assert swept_clearance(shifted, headings) < WS.wall_thickness_m / 2  # the defect
    out, heads = keep_sweep_clear(shifted, headings, WS.walls, WS.tool_length_m, 0.007)
    assert swept_clearance(out, heads) >= 0.007 - SWEEP_SLACK_M - SWEEP_STEP_M / 2 - 1e-9


def test_touchdown_moves_back_until_the_crossbar_covers_no_particle():
    pile = np.array([[0.0, y] for y in np.arange(-0.04, 0.041, 0.013)])
    path = np.array([[0.012, 0.0], [0.05, 0.0]])  # the tool would land on the pile's line
    out, heads = clear_touchdown(path, path_headings(path), pile, WS, back_off_m=0.015)
    assert out.shape[0] == 3
    touch = out[0] - np.array([0.015, 0.0])
    assert crossbar(touch, 0.0).distance(LineString(pile[[0, -1]])) >= R
    assert np.array_equal(out[1:], path) and heads.shape[0] == out.shape[0]


def test_touchdown_leaves_a_clear_start_alone():
    pile = np.array([[0.0, 0.0]])
    path = np.array([[-0.01, 0.0], [0.05, 0.0]])
    out, _ = clear_touchdown(path, path_headings(path), pile, WS, back_off_m=0.015)
    assert np.array_equal(out, path)


def test_clip_keeps_the_path_on_the_table_and_in_the_opening():
    path = np.array([[-1.0, 0.5], [0.19, 0.2], [0.4, 0.2], [0.4, 0.0]])
    out = clip_to_reach(path, WS)
    assert out[:, 0].min() >= WS.table_x[0] and out[:, 1].max() <= WS.table_y[1]
    beyond = out[:, 0] > WS.gate_x
    assert np.all(np.abs(out[beyond, 1]) < WS.gate_opening_m / 2)
    assert out[:, 0].max() <= WS.gate_x + 0.03


@pytest.mark.slow
def test_sweep_for_a_group_around_the_gate_ends_through_the_opening():
    along_walls = [[0.185, y] for y in np.arange(-0.12, 0.121, 0.013)]
    group = scene_from_particles(np.array(along_walls), R).main_group
    ctx = StrategyContext(WS, MPCRefiner(MPCSettings(clearance_m=0.007)), TreeSettings())
    scene = scene_from_particles(np.array(along_walls), R)
    stroke = plan_stroke(sweep_to_gate(group, ctx, "left"), scene, None, WS)
    path = stroke.path
    assert path[-1, 0] > WS.gate_x and abs(path[-1, 1]) < WS.gate_opening_m / 2
    assert stroke.name == "push"
