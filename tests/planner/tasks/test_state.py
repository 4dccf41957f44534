"""Actions' JSON round trip, the task state, preconditions and effects (paper's Table II)."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidAction, PlannerError
from planner.tasks.actions import (
    ARMS,
    Check,
    Grasp,
    Herd,
    Push,
    Release,
    action_from_dict,
    action_to_dict,
)
from planner.tasks.base import Decision, decision_to_action
from planner.tasks.state import (
    DONE,
    TaskPolicy,
    TaskState,
    apply,
    apply_action,
    validate,
    violations,
)


@pytest.mark.parametrize(
    "action",
    [
        Grasp("left"),
        Release("right"),
        Check(),
        Herd("left", [[0.0, 0.0], [0.05, 0.01]], trajectory_index=2),
        Push("right", [[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]], headings=[0.0, 0.0, 0.0]),
    ],
)
def test_action_json_round_trip(action):
    data = json.loads(json.dumps(action_to_dict(action)))
    back = action_from_dict(data)
    assert type(back) is type(action)
    assert back.name == action.name
    if hasattr(action, "path"):
        np.testing.assert_array_equal(back.path, action.path)
        assert back.trajectory_index == action.trajectory_index
        assert (back.headings is None) == (action.headings is None)
    if hasattr(action, "arm"):
        assert back.arm == action.arm


@pytest.mark.parametrize(
    "data, fragment",
    [
        ([], "JSON object"),
        ({"action": "jump"}, "must be one of"),
        ({"action": "grasp"}, "needs an arm"),
        ({"action": "grasp", "arm": "middle"}, "arm must be one of"),
        ({"action": "herd", "arm": "left"}, "needs a path"),
        ({"action": "push", "arm": "left", "path": [[0, 0]]}, "at least 2"),
        ({"action": "push", "arm": "left", "path": [[0, 0], [1, float("nan")]]}, "NaN"),
        (
            {"action": "herd", "arm": "left", "path": [[0, 0], [1, 1]], "trajectory_index": -1},
            ">= 0",
        ),
        (
            {"action": "herd", "arm": "left", "path": [[0, 0], [1, 1]], "trajectory_index": True},
            ">= 0",
        ),
    ],
)
def test_action_from_dict_rejects_hostile_input(data, fragment):
    with pytest.raises(InvalidAction, match=fragment):
        action_from_dict(data)


def test_existing_fields_kept():
    h = Herd("left", [[0, 0], [1, 0]])
    assert (h.arm, h.headings, h.trajectory_index, h.name) == ("left", None, 0, "herd")
    assert not h.path.flags.writeable


def test_state_rejects_bad_values():
    with pytest.raises(InvalidAction, match="holding"):
        TaskState(holding=("left", "left"))
    with pytest.raises(InvalidAction, match="holding"):
        TaskState(holding=("third",))
    with pytest.raises(InvalidAction, match="particles_on_table"):
        TaskState(particles_on_table=-1)
    with pytest.raises(InvalidAction, match="unknown task state"):
        TaskState.from_dict({"holding": [], "speed": 3})
    assert TaskState(holding=("right", "left")).holding == ARMS


def test_state_json_round_trip():
    s = TaskState(holding=("left",), particles_on_table=4, checked_on_table=4, herds=3)
    assert TaskState.from_dict(json.loads(json.dumps(s.to_dict()))) == s


def test_herd_before_grasp_is_refused():
    s = TaskState(particles_on_table=50)
    assert violations("herd", "left", s)
    with pytest.raises(InvalidAction, match="grasp first"):
        validate("push", "right", s)


def test_release_needs_a_clear_check_unless_allowed():
    s = TaskState(holding=("left",), particles_on_table=3)
    assert any("check" in v for v in violations("release", "left", s))
    s = apply("check", None, s, check_count=3)
    assert any("found 3" in v for v in violations("release", "left", s))
    assert violations("release", "left", s, TaskPolicy(allow_release_with_particles=True)) == ()
    s = apply("check", None, s, check_count=0)
    assert violations("release", "left", s) == ()
    assert violations("release", "right", s)  # holds nothing


def test_paper_sequence_reaches_done():
    """The paper's example: grasp, herd, check, push, check, release."""
    s = TaskState(particles_on_table=80)
    s = apply("grasp", "left", s)
    assert s.holding == ("left",)
    s = apply("herd", "left", s)
    assert s.herds == 1 and s.checked_on_table is None
    s = apply("check", None, s, check_count=80)
    assert s.checked_on_table == 80 and s.herds_since_check == 0
    s = apply("push", "left", s.observe(on_table=80))
    assert s.checked_on_table is None
    s = apply("check", None, s, check_count=0)
    s = apply("release", "left", s)
    assert s.done and s.holding == () and s.steps == 6
    with pytest.raises(InvalidAction, match="done"):
        apply("grasp", "left", s)
    assert violations(DONE, None, s) == ()


def test_no_herd_with_an_empty_table():
    s = TaskState(holding=("left",), particles_on_table=0)
    assert any("no particle" in v for v in violations("herd", "left", s))


def test_check_needs_a_count():
    with pytest.raises(InvalidAction, match="count"):
        apply("check", None, TaskState())
    with pytest.raises(InvalidAction, match="check_count"):
        apply("check", None, TaskState(particles_on_table=1), check_count=-2)


def test_apply_action_values():
    s = apply_action(Grasp("right"), TaskState(particles_on_table=5))
    s = apply_action(Herd("right", [[0, 0], [0.1, 0]]), s)
    assert s.herds == 1 and s.last_action == "herd"


def test_decision_validation_and_conversion():
    with pytest.raises(InvalidAction, match="action must be"):
        Decision("fly")
    with pytest.raises(InvalidAction, match="group_index"):
        Decision("herd", "left", group_index=-1)
    with pytest.raises(InvalidAction, match="arm"):
        Decision("herd", "up")
    d = Decision.from_dict({"action": "herd", "arm": "left", "trajectory_index": 1})
    assert Decision.from_dict(d.to_dict()) == d
    a = decision_to_action(d, path=[[0, 0], [0.1, 0]])
    assert isinstance(a, Herd) and a.trajectory_index == 1
    assert isinstance(decision_to_action(Decision("check")), Check)
    with pytest.raises(InvalidAction, match="path"):
        decision_to_action(Decision("push", "left"))
    with pytest.raises(InvalidAction, match="no action"):
        decision_to_action(Decision(DONE))
    assert len(Decision("check", reason="r" * 2000).reason) == 500


KINDS = ("grasp", "herd", "push", "check", "release", DONE)


@settings(max_examples=60)
@given(
    steps=st.lists(
        st.tuples(
            st.sampled_from(KINDS),
            st.sampled_from((None, "left", "right")),
            st.integers(0, 5),
        ),
        max_size=25,
    ),
    allow=st.booleans(),
)
def test_random_sequences_keep_the_invariants(steps, allow):
    """Any sequence: each step is refused with InvalidAction or yields a valid state; a tool
    is released with particles left only when the policy allows it; done is terminal."""
    policy = TaskPolicy(allow_release_with_particles=allow)
    s = TaskState(particles_on_table=5)
    for kind, arm, count in steps:
        before = s
        try:
            s = apply(kind, arm, s, check_count=count, policy=policy)
        except PlannerError:
            assert violations(kind, arm, before, policy) or (kind == "check")
            continue
        assert not violations(kind, arm, before, policy)
        if kind == "release" and not allow:
            assert before.checked_on_table == 0
        if before.done and kind != DONE:
            pytest.fail("an action ran after done")
        assert set(s.holding) <= set(ARMS)


def test_decision_to_action_takes_the_chosen_candidate():
    cands = [np.array([[0.0, 0.0], [0.1, 0.0]]), np.array([[0.0, 0.1], [0.2, 0.0]])]
    a = decision_to_action(Decision("push", "left", trajectory_index=1), candidates=cands)
    np.testing.assert_array_equal(a.path, cands[1])
    with pytest.raises(InvalidAction, match="out of range"):
        decision_to_action(Decision("push", "left", trajectory_index=2), candidates=cands)
