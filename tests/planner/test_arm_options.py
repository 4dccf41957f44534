"""The arms.* episode params: one arm only, the fence; bad values are clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from planner.errors import InvalidInput
from planner.loop.arm_options import ArmOptions
from planner.loop.arms import ArmChooser
from planner.loop.setup import with_arm_options
from planner.strategies.base import Motion
from planner.tasks.factory import TaskPlannerSettings
from planner.tasks.rules import RuleSettings


def test_defaults_are_both_arms_without_a_fence():
    o = ArmOptions.from_params({"mode": "arms", "rules.x": 1})
    assert o == ArmOptions() and o.arms == ("left", "right") and not o.fence


@pytest.mark.parametrize(
    "params, arms, fence",
    [
        ({"arms.only": "left"}, ("left",), False),
        ({"arms.only": "right"}, ("right",), False),
        ({"arms.only": "both"}, ("left", "right"), False),
        ({"arms.fence": True}, ("left", "right"), True),
        ({"arms.fence": "false"}, ("left", "right"), False),
        ({"arms.fence": 1}, ("left", "right"), True),
    ],
)
def test_values_read_from_params(params, arms, fence):
    o = ArmOptions.from_params(params)
    assert o.arms == arms and o.fence is fence


@pytest.mark.parametrize(
    "params, match",
    [
        ({"arms.only": "middle"}, "arms.only must be one of"),
        ({"arms.only": 3}, "arms.only must be one of"),
        ({"arms.fence": "maybe"}, "arms.fence must be true or false"),
        ({"arms.fence": 2}, "arms.fence must be true or false"),
        ({"arms.colour": "red"}, "unknown arm settings"),
        ({"arms.only": "left", "arms.fence": True}, "needs both arms"),
    ],
)
def test_bad_values_are_clear_errors(params, match):
    with pytest.raises(InvalidInput, match=match):
        ArmOptions.from_params(params)


def test_one_arm_is_the_rules_arm_and_a_contradiction_is_refused():
    ts = with_arm_options(TaskPlannerSettings(), {"arms.only": "right"})
    assert ts.rules.default_arm == "right"
    assert with_arm_options(TaskPlannerSettings(), {}) == TaskPlannerSettings()
    left = TaskPlannerSettings(rules=RuleSettings(default_arm="left"))
    with pytest.raises(InvalidInput, match="contradicts arms.only"):
        with_arm_options(left, {"arms.only": "right"})


def test_the_chooser_of_a_one_arm_run_never_hands_a_stroke_to_the_other_arm():
    from planner.stroke import plan_stroke
    from planner.workspace import default_workspace

    def plan(m):
        return plan_stroke(m, None, None, default_workspace())

    path = np.array([[-0.2, 0.0], [-0.1, 0.0]])
    motion = Motion("herd", "left", path)
    refused = []

    def refusal(s):
        refused.append(s.arm)
        return None if s.arm == "right" else "the left arm cannot"

    one = ArmChooser(plan, refusal, {"left", "right"}.__contains__, None, None, ("left",))
    chosen, why = one.executable(motion, plan(motion))
    assert chosen.arm == "left" and why is not None and set(refused) == {"left"}
    both = ArmChooser(plan, refusal, {"left", "right"}.__contains__, None, None, ("left", "right"))
    assert both.executable(motion, plan(motion))[0].arm == "right"
