"""The robot executor runs a fenced stroke (planner.fence) as the twin does: the fence arm's
lowering, the herding stroke, then the fence arm's park, each approved by the safety guard
before anything moves."""

from __future__ import annotations

import numpy as np
import pytest

from clients.poses import invert_transform, transform_points
from planner.fence import Fence, FencedStroke, fence_stroke, is_fence
from planner.loop.arms import _STROKE_FIELDS
from planner.loop.protocol import ExecutionRefused
from planner.stroke.value import StrokeSettings
from planner.tasks.actions import Grasp
from tests.clients.test_robot_executor import make, moving, stroke


def fenced(herd, at=(-0.20, 0.268), arm="right"):
    pose = np.array([at[0], at[1], StrokeSettings().work_z_m, np.pi / 2])
    fence = Fence(arm, "y_max", pose, fence_stroke(arm, pose, StrokeSettings()))
    return FencedStroke(**{f: getattr(herd, f) for f in _STROKE_FIELDS}, fence=fence)


def test_the_fence_is_lowered_held_through_the_stroke_and_parked(example_dict, make_config):
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg)
    ex.execute(Grasp("left"))
    ex.execute(Grasp("right"))
    s = fenced(stroke("left", y=0.19))
    assert is_fence(s.fence.stroke) and not is_fence(s)
    assert ex.refusal(s) is None
    ex.execute(s)
    calls = [c[:2] for c in be.calls if c[0] in ("stroke", "park")]
    # the herding push ends lifted: its arm parks at once, then the fence arm parks
    assert calls == [("stroke", "right"), ("stroke", "left"), ("park", "left"), ("park", "right")]
    _, _, down, times = [c for c in be.calls if c[0] == "stroke"][0]
    np.testing.assert_array_equal(times, s.fence.stroke.times)
    xyz = transform_points(invert_transform(cfg.arms["right"].T_base_table), down[:, :3])
    assert np.linalg.norm(np.ptp(xyz[:, :2], axis=0)) <= 0.001 + 1e-9  # lowered, no slide
    np.testing.assert_allclose(xyz[-1, :2], s.fence.pose[:2], atol=0.0006)
    assert "right" not in ex.down and not latch.tripped


def test_a_fence_outside_the_envelope_refuses_the_whole_stroke_before_moving(
    example_dict, make_config
):
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg)
    ex.execute(Grasp("left"))
    ex.execute(Grasp("right"))
    s = fenced(stroke("left", y=0.19), at=(0.34, 0.0))  # the fence in the box
    why = ex.refusal(s)
    assert why is not None and "envelope" in why
    with pytest.raises(ExecutionRefused, match="envelope"):
        ex.execute(s)
    assert [c[0] for c in moving(be)] == ["grasp", "grasp"] and not latch.tripped


def test_a_fence_arm_without_its_tool_is_refused_before_moving(example_dict, make_config):
    cfg = make_config(example_dict)
    ex, be, _ = make(cfg)
    ex.execute(Grasp("left"))
    with pytest.raises(ExecutionRefused, match="right arm holds no tool"):
        ex.execute(fenced(stroke("left", y=0.19)))
    assert [c[0] for c in moving(be)] == ["grasp"]
