"""The twin executes a fenced stroke (planner.fence): the fence arm's tool goes down on empty
table, stays down while the other arm strokes, and is parked after; an arm that cannot reach
the fence refuses it before anything moves."""

from __future__ import annotations

import numpy as np
import pytest

from planner.fence import FencedStroke, plan_fence
from planner.loop.arms import _STROKE_FIELDS, fenced
from planner.stroke.plan import assemble_stroke
from planner.tasks.actions import Grasp
from twin.cell import CellConfig, HerdingCell
from twin.executor import TwinExecutor


def herd_along(ex, y=0.19, x0=-0.20, x1=0.0, arm="left"):
    path = np.column_stack([np.linspace(x0, x1, 6), np.full(6, y)])
    return assemble_stroke(arm, "herd", path, np.zeros(6), ex.settings)


@pytest.fixture
def kinematic():
    with HerdingCell(CellConfig(mode="kinematic")) as cell:
        cell.reset(seed=0, options={"particles": 74, "layout": "blob"})
        ex = TwinExecutor(cell, 74, render=False)
        ex.execute(Grasp("left"))
        ex.execute(Grasp("right"))
        yield cell, ex


def test_the_fence_stands_through_the_other_arms_stroke_and_is_parked_after(kinematic):
    cell, ex = kinematic
    herd = herd_along(ex)
    centres = ex.observe().true_centres
    out = fenced(herd, centres, cell.workspace, "right", ex.settings, ex.refusal)
    assert isinstance(out, FencedStroke) and out.fence is not None
    hover = ex.settings.hover_z_m
    seen = []
    step = cell.step

    def spy(action):
        result = step(action)
        seen.append((action.arm, float(cell.observe(render=False).tool_poses["right"][2])))
        return result

    cell.step = spy  # type: ignore[method-assign]
    ex.execute(out)
    # after the fence's lowering and after the left arm's stroke the right tool is down
    assert [a for a, _ in seen] == ["right", "left"]
    assert all(z < 0.01 for _, z in seen)
    assert cell.observe(render=False).tool_poses["right"][2] > hover - 0.01  # parked after
    xy = cell.observe(render=False).tool_poses["left"][:2]
    assert xy == pytest.approx(herd.poses[-1][:2], abs=0.01)


def test_a_fence_the_fence_arm_cannot_reach_is_refused_before_anything_moves():
    with HerdingCell(CellConfig(mode="arms")) as cell:
        cell.reset(seed=0, options={"particles": 74, "layout": "blob"})
        ex = TwinExecutor(cell, 74, render=False)
        herd = herd_along(ex)
        assert 0 < ex.score(herd) <= 1 and 0 < ex.speed_fraction(herd) < 1  # the left arm can
        fence = plan_fence(herd, np.zeros((0, 2)), cell.workspace, "right", ex.settings)
        assert fence is not None and fence.edge == "y_max"
        s = FencedStroke(**{f: getattr(herd, f) for f in _STROKE_FIELDS}, fence=fence)
        before = cell.observe(render=False).tool_poses
        why = ex.refusal(s)
        assert why is not None and why.startswith("the fence: the right arm")
        assert (
            fenced(herd, np.zeros((0, 2)), cell.workspace, "right", ex.settings, ex.refusal) is None
        )
        after = cell.observe(render=False).tool_poses
        for arm in before:
            np.testing.assert_array_equal(before[arm], after[arm])
