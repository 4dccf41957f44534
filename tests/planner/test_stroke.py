"""The executable stroke: its value, its timing (closed forms) and the rules plan_stroke
applies (pure; no twin)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidInput
from planner.mpc import RefinedTrajectory
from planner.scene import scene_from_particles
from planner.strategies.paths import make_motion
from planner.stroke import Stroke, StrokeSettings, ToolState, plan_stroke
from planner.stroke.plan import touchdown_point
from planner.stroke.rules import allowed_region, crossbar_clearance, densify
from planner.workspace import default_workspace

WS = default_workspace()
S = StrokeSettings()
VERTICAL_S = (S.hover_z_m - S.work_z_m) / S.lower_speed_mps


def test_a_straight_stroke_takes_the_closed_form_time_in_four_parts():
    path = np.array([[-0.2, 0.0], [-0.1, 0.0]])
    stroke = plan_stroke(make_motion("push", "left", path), None, None, WS, S)
    assert stroke.parts == ("approach", "lower", "stroke", "stroke", "lift")
    expected = 2 * VERTICAL_S + (S.back_off_m + 0.1) / S.tool_speed_mps
    assert stroke.duration_s == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(stroke.poses[0], [-0.2 - S.back_off_m, 0.0, S.hover_z_m, 0.0])
    np.testing.assert_allclose(stroke.poses[-1], [-0.1, 0.0, S.hover_z_m, 0.0])
    assert stroke.lifted and not stroke.ends_down and stroke.name == "push"


def test_a_turn_slows_the_stroke_so_the_crossbar_ends_keep_the_tool_speed():
    # 2 cm then a right angle: the heading turns by pi/2 along the first segment
    path = np.array([[-0.2, 0.0], [-0.18, 0.0], [-0.18, 0.05]])
    stroke = plan_stroke(make_motion("herd", "left", path), None, None, WS, S)
    t = stroke.times
    turn_s = (math.pi / 2) * S.turn_arm_m / S.tool_speed_mps  # 1.57 s > 0.02 / 0.05
    assert t[3] - t[2] == pytest.approx(max(0.02 / S.tool_speed_mps, turn_s))
    assert t[4] - t[3] == pytest.approx(0.05 / S.tool_speed_mps)


@settings(max_examples=40)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=20))
def test_at_interpolates_linearly_between_keyframes(fractions):
    path = np.array([[-0.2, -0.1], [-0.1, -0.05], [0.0, 0.05]])
    stroke = plan_stroke(make_motion("push", "right", path), None, None, WS, S)
    np.testing.assert_allclose(stroke.at(stroke.times), stroke.poses, atol=1e-12)
    for f in fractions:
        i = 2  # a slide segment
        t = stroke.times[i] + f * (stroke.times[i + 1] - stroke.times[i])
        want = stroke.poses[i] + f * (stroke.poses[i + 1] - stroke.poses[i])
        np.testing.assert_allclose(stroke.at([t])[0], want, atol=1e-9)
    samples = stroke.sample(0.01)
    np.testing.assert_allclose(samples[-1], stroke.poses[-1])
    assert samples.shape[0] == math.ceil(stroke.duration_s / 0.01 - 1e-9)


def _refined_line(v_mps: float, dt_s: float, steps: int) -> RefinedTrajectory:
    x = -0.25 + v_mps * dt_s * np.arange(steps + 1)
    states = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    controls = np.column_stack([np.full(steps, v_mps), np.zeros(steps)])
    return RefinedTrajectory(states, controls, "optimal", math.inf, 0.01, False, "sqpmethod")


@pytest.mark.parametrize("v", [0.03, 0.08, 0.14])
def test_the_mpc_speeds_time_the_slide_within_the_tool_limit(v):
    dt, steps = 0.08, 20
    refined = _refined_line(v, dt, steps)
    motion = make_motion("push", "left", refined.states[:, :2], headings=refined.states[:, 2],
                         refined=refined, timed=True)  # fmt: skip
    s = StrokeSettings(mpc_timing=True, max_speed_mps=0.10)
    stroke = plan_stroke(motion, None, None, WS, s, mpc_dt_s=dt)
    length = v * dt * steps
    slide = stroke.times[-2] - stroke.times[1]  # lowered pose -> last path point
    v_run = min(v, s.max_speed_mps)
    assert slide == pytest.approx((S.back_off_m + length) / v_run, rel=1e-6)
    assert stroke.timed_by_mpc and stroke.mpc_status == "optimal"
    untimed = plan_stroke(motion, None, None, WS, StrokeSettings(mpc_timing=False), mpc_dt_s=dt)
    assert not untimed.timed_by_mpc


def test_a_herd_near_the_tool_on_the_table_runs_on_without_a_lift():
    s = StrokeSettings(run_on_m=0.05)
    here = np.array([-0.21, 0.01, s.work_z_m, 0.3])
    path = np.array([[-0.2, 0.0], [-0.12, 0.0]])
    stroke = plan_stroke(make_motion("herd", "left", path), None, ToolState(here), WS, s)
    assert not stroke.lifted and stroke.ends_down
    assert set(stroke.parts) == {"stroke"}
    np.testing.assert_allclose(stroke.poses[0], here, atol=1e-7)
    assert np.all(stroke.poses[:, 2] == s.work_z_m)
    # far from the tool, in the air, or a push: from the air, and a push lifts at its end
    far = ToolState(np.array([0.1, 0.2, s.work_z_m, 0.0]))
    air = ToolState(np.array([-0.21, 0.01, s.hover_z_m, 0.0]))
    for tool, kind in ((far, "herd"), (air, "herd"), (ToolState(here), "push")):
        other = plan_stroke(make_motion(kind, "left", path), None, tool, WS, s)
        assert other.lifted and other.parts[:2] == ("approach", "lower")
        assert other.ends_down == (kind == "herd")


def test_paths_are_clipped_to_the_region_and_touch_down_off_the_particles():
    for path in (np.array([[-0.5, 0.4], [-0.2, 0.3]]), np.array([[0.1, 0.0], [0.3, 0.0]])):
        stroke = plan_stroke(make_motion("push", "left", path), None, None, WS, S)
        assert np.all(allowed_region(densify(stroke.path, 0.005), WS, S.gate_entry_m))
    assert stroke.path[-1, 0] == pytest.approx(WS.gate_x + 0.025)
    with pytest.raises(InvalidInput, match="leaves the region"):  # through a gate wall
        plan_stroke(make_motion("push", "left", np.array([[0.1, 0.2], [0.3, 0.2]])), None,
                    None, WS, S)  # fmt: skip
    pile = np.array([[-0.2, y] for y in np.arange(-0.04, 0.041, 0.013)])
    scene = scene_from_particles(pile, WS.particle_radius_m)
    motion = make_motion("herd", "left", np.array([[-0.188, 0.0], [-0.1, 0.0]]), touchdown=True)
    moved = plan_stroke(motion, scene, None, WS, S)
    assert moved.path.shape[0] == 3 and moved.path[0, 0] < -0.188  # moved back along -x
    touch = moved.poses[1, :2]
    assert np.min(np.abs(touch[0] - pile[:, 0])) >= WS.particle_radius_m


def test_bad_paths_and_bad_strokes_are_refused():
    with pytest.raises(InvalidInput, match="finite"):
        plan_stroke(make_motion("herd", "left", np.array([[0.0, np.nan], [0.1, 0.0]])), None,
                    None, WS, S)  # fmt: skip
    poses = np.zeros((3, 4))
    with pytest.raises(InvalidInput, match="never decrease"):
        Stroke("left", "herd", poses, [0.0, 2.0, 1.0], ("stroke",) * 3, poses[:, :2], poses[:, 3])
    with pytest.raises(InvalidInput, match="kind"):
        Stroke("left", "grasp", poses, [0.0, 1.0, 2.0], ("stroke",) * 3, poses[:, :2],
               poses[:, 3])  # fmt: skip
    with pytest.raises(InvalidInput, match="run_on_m"):
        StrokeSettings(run_on_m=-1.0)


def _bar_gap_to_walls(point, heading, ws) -> float:
    """Independent crossbar-to-wall distance: 201 points along the bar against each wall
    segment's 401 points (metres)."""
    n = np.array([-math.sin(heading), math.cos(heading)])
    bar = np.asarray(point) + np.linspace(-0.5, 0.5, 201)[:, None] * ws.tool_length_m * n
    gaps = []
    for a, b in np.asarray(ws.walls):
        seg = a + np.linspace(0.0, 1.0, 401)[:, None] * (b - a)
        gaps.append(np.linalg.norm(bar[:, None, :] - seg[None, :, :], axis=2).min())
    return float(min(gaps))


def test_touchdown_never_lowers_the_crossbar_onto_a_gate_wall():
    """Seen in arms mode (seed 0, 74 candies): a push starting beside the right gate wall,
    heading back into the table, was lowered 15 mm behind its start with the crossbar's end
    on the wall's top; the tool stuck there (3.3 cm tracking lag) and ten pushes in a row
    delivered nothing."""
    ws = default_workspace()
    s = StrokeSettings()
    start, heading = np.array([0.178, -0.108]), 2.787
    naive = start - s.back_off_m * np.array([math.cos(heading), math.sin(heading)])
    assert _bar_gap_to_walls(naive, heading, ws) < ws.wall_thickness_m / 2  # on the wall
    p = touchdown_point(start, heading, s, ws, clearance_m=0.007)
    assert _bar_gap_to_walls(p, heading, ws) >= 0.007 - 1e-4
    assert np.linalg.norm(p - start) <= s.back_off_m + 0.05 + 1e-9


def test_the_slide_from_the_touchdown_never_drags_the_crossbar_through_a_gate_wall():
    """Seen in arms mode (development seed 49, 131 candies): the last candy lay against the
    left gate wall's end; the touch-down was shifted 4.5 cm sideways, beyond the gate, where
    the crossbar was clear of the walls, but the slide from there to the stroke's start
    swept the crossbar's end through the wall and threw the candy 0.5 m off the table."""
    ws, s = default_workspace(), StrokeSettings()
    start, heading = np.array([0.1951, 0.07248]), -2.65102
    here_gap = _bar_gap_to_walls(start, heading, ws)
    p = touchdown_point(start, heading, s, ws, clearance_m=0.007)
    slide = [p + (start - p) * t for t in np.linspace(0.0, 1.0, 201)]
    worst = min(_bar_gap_to_walls(q, heading, ws) for q in slide)
    assert worst >= min(0.007, here_gap) - 5e-4  # the dense check, not the planner's samples
    assert worst > ws.wall_thickness_m / 2  # never inside a wall


def test_touchdown_far_from_walls_keeps_the_full_back_off():
    ws, s = default_workspace(), StrokeSettings()
    start, heading = np.array([-0.1, 0.05]), 0.3
    p = touchdown_point(start, heading, s, ws)
    expected = start - s.back_off_m * np.array([math.cos(heading), math.sin(heading)])
    assert np.allclose(p, expected, atol=1e-9)


def test_touchdown_without_walls_keeps_the_full_back_off():
    """A plan request may describe a cell without walls (was a 500 on /v1/plan: the wall
    clearance of the touch-down took the min of no walls)."""

    class NoWalls(type(default_workspace())):  # the service's RequestCell does the same
        @property
        def walls(self) -> np.ndarray:
            return np.zeros((0, 2, 2))

    ws, s = NoWalls(), StrokeSettings()
    start, heading = np.array([0.0, 0.0]), 0.0
    assert crossbar_clearance(start, heading, ws.walls, ws.tool_length_m) == np.inf
    p = touchdown_point(start, heading, s, ws)
    assert np.allclose(p, start - np.array([s.back_off_m, 0.0]))
