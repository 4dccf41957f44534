"""The scored arm choice and the alternatives to a stroke no arm can execute."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.loop.arms import HANDOVER_GAIN, SLOWDOWN_MARGIN, alternatives, choose_arm
from planner.strategies.base import Motion


@dataclass(frozen=True)
class FakeStroke:
    """Stands in for a planner Stroke: only its arm matters to the choice."""

    arm: str
    name: str = "herd"


def choose(scores: dict[str, float], planned: str, held: set[str]):
    def score(s):
        return scores[s.arm]

    def refusal(s):
        return None if scores[s.arm] > 0 else f"the {s.arm} arm cannot"

    return choose_arm(
        FakeStroke(planned), FakeStroke, refusal, ("left", "right"), held.__contains__, score
    )


def test_the_best_scoring_arm_gets_the_stroke():
    chosen, why = choose({"left": 0.3, "right": 0.9}, "left", {"left", "right"})
    assert chosen.arm == "right" and "better" in str(why)
    chosen, why = choose({"left": 0.9, "right": 0.3}, "left", {"left", "right"})
    assert chosen.arm == "left" and why is None


def test_an_arm_without_its_tool_must_be_clearly_better():
    small = {"left": 0.5, "right": 0.5 + HANDOVER_GAIN / 2}
    assert choose(small, "left", {"left"})[0].arm == "left"
    large = {"left": 0.5, "right": 0.5 + 2 * HANDOVER_GAIN}
    assert choose(large, "left", {"left"})[0].arm == "right"


def test_unreachable_stroke_is_handed_to_the_other_arm_and_none_stays_for_refusal():
    chosen, _ = choose({"left": 0.0, "right": 0.2}, "left", {"left"})
    assert chosen.arm == "right"  # even without its tool: the left arm cannot
    chosen, why = choose({"left": 0.0, "right": 0.0}, "left", {"left", "right"})
    assert chosen.arm == "left" and "cannot" in str(why)


def test_alternatives_are_the_other_candidates_then_the_turned_crossbar():
    path = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.1]])
    cands = (path, np.array([[0.0, 0.05], [0.1, 0.05]]), np.array([[0.0, -0.05], [0.1, 0.0]]))
    m = Motion("herd", "left", path, candidates=cands, selected=0)
    alts = alternatives(m)
    assert [a.selected for a in alts[:-1]] == [1, 2]
    np.testing.assert_array_equal(alts[0].path, cands[1])
    assert all(a.clear_walls and a.touchdown and a.refined is None for a in alts[:-1])
    turned = alts[-1]
    np.testing.assert_array_equal(turned.path, path)
    travel = np.array([0.0, np.pi / 2, np.pi / 2])  # direction of travel per waypoint
    diff = (turned.headings - travel + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(np.abs(diff), np.pi, atol=1e-12)


def _plan(motion: Motion):
    from planner.stroke import plan_stroke
    from planner.workspace import default_workspace

    return plan_stroke(motion, None, None, default_workspace())


def _chooser(refusal, speed=None, held=("left",)):
    from planner.loop.arms import ArmChooser

    return ArmChooser(_plan, refusal, set(held).__contains__, None, speed, ("left", "right"))


PATH = np.array([[-0.2, 0.0], [-0.1, 0.0], [-0.05, 0.02]])


def test_a_stroke_too_fast_for_a_joint_near_a_singularity_is_slowed_not_refused():
    motion = Motion("herd", "left", PATH)
    planned = _plan(motion)
    need = 2.0 * planned.duration_s  # the wrist would turn twice its limit at planned speed

    def refusal(s):
        return None if s.duration_s >= need - 1e-9 else f"the {s.arm} arm would need joint 6 fast"

    def speed(s):  # joint speed scales as 1 / duration along the same joint path
        return need / s.duration_s

    chosen, why = _chooser(refusal, speed).executable(motion, planned)
    assert refusal(chosen) is None and "slowed" in str(why)
    np.testing.assert_array_equal(chosen.poses, planned.poses)  # the same path, retimed
    np.testing.assert_allclose(chosen.times, planned.times * 2.0 * SLOWDOWN_MARGIN)


def test_a_stroke_no_arm_reaches_is_replaced_by_another_candidate():
    other = np.array([[-0.2, 0.1], [-0.1, 0.1]])
    motion = Motion("herd", "left", PATH, candidates=(PATH, other), selected=0)

    def refusal(s):  # the planned path passes a singularity for both arms; the other does not
        return "too near a singularity" if abs(s.poses[0, 1]) < 0.05 else None

    chosen, why = _chooser(refusal, lambda s: 0.5).executable(motion, _plan(motion))
    assert refusal(chosen) is None and "alternative" in str(why)
    assert chosen.selected == 1 and chosen.arm == "left"


def test_a_stroke_nothing_rescues_stays_with_its_refusal():
    motion = Motion("herd", "left", PATH)
    planned = _plan(motion)
    chosen, why = _chooser(lambda s: "cannot reach", lambda s: float("inf")).executable(
        motion, planned
    )
    assert chosen is planned and why == "cannot reach"


def test_slowed_stretches_times_and_rejects_a_speed_up():
    import pytest

    from planner.errors import InvalidInput

    s = _plan(Motion("herd", "left", PATH))
    slow = s.slowed(3.0)
    np.testing.assert_allclose(slow.times, 3.0 * s.times)
    np.testing.assert_array_equal(slow.poses, s.poses)
    for bad in (0.5, float("nan"), True):
        with pytest.raises(InvalidInput):
            s.slowed(bad)


def _full_rule(scores: dict[str, float], planned: str, held: set[str]) -> str:
    """The scored choice with every arm scored (the rule as stated, the reference)."""
    able = {a: v for a, v in scores.items() if v > 0}
    if not able:
        return planned
    top = max(able, key=lambda a: (able[a], a == planned))
    holding = {a: v for a, v in able.items() if a in held}
    if holding:
        top_held = max(holding, key=lambda a: (holding[a], a == planned))
        if able[top] <= holding[top_held] + HANDOVER_GAIN:
            top = top_held
    return top


def test_the_other_arm_is_not_scored_when_it_cannot_win_and_the_choice_is_the_same():
    """With the planned arm alone holding its tool and scoring >= 1 - HANDOVER_GAIN, the
    other arm (without its tool) cannot win: it is neither planned nor scored. Over a grid
    of scores and holdings the choice equals the rule with every arm scored."""
    calls: list[str] = []

    def run(scores, planned, held):
        def score(s):
            calls.append(s.arm)
            return scores[s.arm]

        def replan(arm):
            calls.append(f"plan {arm}")
            return FakeStroke(arm)

        return choose_arm(
            FakeStroke(planned), replan, lambda s: None, ("left", "right"), held.__contains__,
            score,
        )  # fmt: skip

    calls.clear()
    assert run({"left": 1 - HANDOVER_GAIN, "right": 1.0}, "left", {"left"})[0].arm == "left"
    assert calls == ["left"]
    calls.clear()
    assert run({"left": 0.7, "right": 1.0}, "left", {"left"})[0].arm == "right"
    assert calls == ["left", "plan right", "right"]
    grid = (0.0, 0.3, 0.5, 0.74, 0.75, 0.76, 0.9, 1.0)
    for sl in grid:
        for sr in grid:
            for held in (set(), {"left"}, {"right"}, {"left", "right"}):
                for planned in ("left", "right"):
                    scores = {"left": sl, "right": sr}
                    assert run(scores, planned, held)[0].arm == _full_rule(scores, planned, held)
