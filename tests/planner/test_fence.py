"""The idle arm's fence (planner.fence): where it goes, clear of candies and of the herding
tool, and the arms' links clear of each other."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.cell_layout import default_layout
from planner.errors import InvalidInput
from planner.fence import (
    BAR_HALF_THICKNESS_M,
    FenceSettings,
    bar_ends,
    fence_candidates,
    is_fence,
    links_clear,
    open_edges,
    plan_fence,
    point_segment_distance,
    segment_distance,
)
from planner.reach import ArmModel, good_solutions
from planner.stroke.value import Stroke, StrokeSettings
from planner.workspace import default_workspace

WS = default_workspace()
SS = StrokeSettings()
FS = FenceSettings()


def slide(a, b, arm="left"):
    """A herding stroke sliding straight from a to b (heading along it)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    yaw = float(np.arctan2(*(b - a)[::-1]))
    pts = [a, a, *np.linspace(a, b, 6)[1:]]
    z = [SS.hover_z_m] + [SS.work_z_m] * (len(pts) - 1)
    poses = np.array([[p[0], p[1], zz, yaw] for p, zz in zip(pts, z, strict=True)])
    parts = ("approach", "lower", *["stroke"] * (len(pts) - 2))
    return Stroke(arm, "herd", poses, np.arange(len(pts)) * 0.5, parts, poses[:, :2], poses[:, 3])


def test_a_stroke_along_a_side_edge_gets_a_fence_parallel_to_it_between_pile_and_edge():
    s = slide((-0.20, 0.19), (0.0, 0.19))  # crossbar ends at y = 0.14 .. 0.24: 4 cm from y_max
    pile = np.array([[-0.1, 0.19], [-0.05, 0.20], [0.0, 0.17]])
    f = plan_fence(s, pile, WS, "right", SS, FS)
    assert f is not None and f.arm == "right" and f.edge == "y_max"
    # the crossbar lies along the edge (heading straight out over it), inset 12 mm
    assert f.pose[1] == pytest.approx(WS.table_y[1] - FS.insets_m[0])
    assert f.pose[3] == pytest.approx(np.pi / 2)
    ends = bar_ends(f.pose, WS.tool_length_m / 2)
    assert ends[:, 1] == pytest.approx([f.pose[1]] * 2)
    # between the pile and the edge, at the stroke's start (its nearest point, first found)
    assert f.pose[1] > pile[:, 1].max() and f.pose[0] == pytest.approx(s.poses[1, 0])
    assert f.stroke.arm == "right" and f.stroke.ends_down and is_fence(f.stroke)
    assert f.stroke.poses[-1][2] == SS.work_z_m and not is_fence(s)


def test_a_stroke_at_the_back_edge_fences_the_back_edge():
    s = slide((-0.30, 0.0), (-0.10, 0.0))  # tooltip 6 cm from x_min
    f = plan_fence(s, np.zeros((0, 2)), WS, "right", SS, FS)
    assert f is not None and f.edge == "x_min"
    assert f.pose[0] == pytest.approx(WS.table_x[0] + FS.insets_m[0])
    assert f.pose[3] == pytest.approx(np.pi) or f.pose[3] == pytest.approx(-np.pi)


def test_no_fence_far_from_every_open_edge_or_for_the_herding_arm():
    s = slide((-0.15, 0.0), (0.05, 0.0))
    assert plan_fence(s, np.zeros((0, 2)), WS, "right", SS, FS) is None
    with pytest.raises(InvalidInput, match="idle arm"):
        plan_fence(s, np.zeros((0, 2)), WS, "left", SS, FS)


def test_the_fence_moves_along_the_edge_off_candies_under_it():
    s = slide((-0.20, 0.19), (0.0, 0.19))
    y = WS.table_y[1] - FS.insets_m[0]
    x = s.poses[1, 0]
    under = np.array([[x, y], [x + 0.01, y - 0.01]])  # on the nominal spot
    f = plan_fence(s, under, WS, "right", SS, FS)
    assert f is not None and f.pose[0] != pytest.approx(x)
    a, b = bar_ends(f.pose, WS.tool_length_m / 2)
    gap = WS.particle_radius_m + BAR_HALF_THICKNESS_M + FS.candy_clear_m
    assert point_segment_distance(under, a, b).min() >= gap - 1e-9


def test_a_stroke_crowding_the_edge_leaves_no_room_for_a_fence():
    s = slide((-0.20, 0.25), (0.0, 0.25))  # crossbar reaches 3 cm past the edge line
    assert plan_fence(s, np.zeros((0, 2)), WS, "right", SS, FS) is None


def test_segment_distance_closed_form():
    o = np.zeros(2)
    assert segment_distance(o, np.array([1.0, 0]), np.array([0.5, -1]), np.array([0.5, 1])) == 0
    d = segment_distance(o, np.array([1.0, 0]), np.array([2.0, 1]), np.array([2.0, 3]))
    assert d == pytest.approx(np.hypot(1, 1))


def test_fence_settings_refuse_bad_values():
    with pytest.raises(InvalidInput):
        FenceSettings(near_edge_m=-0.1)
    with pytest.raises(InvalidInput):
        FenceSettings(insets_m=())


def _gaps(left_pose, right_pose):
    layout = default_layout()
    left = ArmModel(layout.mount("left"), layout)
    right = ArmModel(layout.mount("right"), layout)
    ql = good_solutions(left, np.asarray(left_pose, float))
    qr = good_solutions(right, np.asarray(right_pose, float))
    return [links_clear(left, a[None], right, b, 0.01) for a in ql for b in qr]


def test_links_clear_of_each_other_over_their_own_sides_not_at_one_point():
    apart = _gaps([-0.1, 0.2, 0.1, 0.0], [-0.1, -0.2, 0.1, 0.0])  # tools 0.4 m apart
    assert max(g for _, g in apart) > 0.1 and any(ok for ok, _ in apart)
    together = _gaps([-0.1, 0.0, 0.05, 0.0], [-0.1, 0.0, 0.05, 0.0])  # both tools at one point
    assert together and not any(ok for ok, _ in together)
    assert all(g < 0 for _, g in together)


@settings(max_examples=120, deadline=None)
@given(
    a=st.tuples(st.floats(-0.34, 0.18), st.floats(-0.26, 0.26)),
    length=st.floats(0.03, 0.25),
    angle=st.floats(-np.pi, np.pi),
    candies=st.lists(st.tuples(st.floats(-0.36, 0.2), st.floats(-0.28, 0.28)), max_size=40),
)
def test_any_fence_is_on_the_table_clear_of_candies_and_tool_and_nearer_the_edge(
    a, length, angle, candies
):
    a = np.asarray(a)
    b = np.clip(a + length * np.array([np.cos(angle), np.sin(angle)]), [-0.35, -0.27], [0.19, 0.27])
    if np.linalg.norm(b - a) < 0.01:
        return
    s = slide(a, b)
    cs = np.asarray(candies, dtype=float).reshape(-1, 2)
    every = list(fence_candidates(s, cs, WS, "right", SS, FS))
    first = plan_fence(s, cs, WS, "right", SS, FS)
    assert (first is None) == (not every)
    if first is not None:
        np.testing.assert_array_equal(first.pose, every[0].pose)
    for f in every:
        _check_fence(s, cs, f)


def _check_fence(s, cs, f):
    half = WS.tool_length_m / 2
    ends = bar_ends(f.pose, half)
    (x0, x1), (y0, y1) = WS.table_x, WS.table_y
    assert np.all((ends[:, 0] >= x0) & (ends[:, 0] <= x1) & (ends[:, 1] >= y0) & (ends[:, 1] <= y1))
    gap = WS.particle_radius_m + BAR_HALF_THICKNESS_M + FS.candy_clear_m
    if len(cs):
        assert point_segment_distance(cs, *ends).min() >= gap - 1e-9
    for p in s.poses:
        assert segment_distance(*ends, *bar_ends(p, half)) >= FS.tool_clear_m - 1e-9
    edge = {e.name: e for e in open_edges(WS)}[f.edge]
    fence_d = float(edge.distance(f.pose[None, :2])[0])
    stroke_d = float(edge.distance(s.poses[1:, :2]).min())
    assert fence_d < stroke_d  # between the stroke and the edge it guards
    assert fence_d <= FS.near_edge_m
    along = edge.coordinate(np.vstack([s.poses[1:, :2], *(bar_ends(p, half) for p in s.poses[1:])]))
    c = float(edge.coordinate(f.pose[None, :2])[0])
    assert along.min() - half - 1e-9 <= c <= along.max() + half + 1e-9  # beside the slide
