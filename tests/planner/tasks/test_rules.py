"""The rule-based planner on scripted scenes, and its decisions always pass validation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidInput
from planner.tasks.factory import make_task_planner
from planner.tasks.rules import RulePlanner, RuleSettings
from planner.tasks.state import DONE, TaskState, apply
from planner.tasks.validation import decision_violations

GATE = np.array([0.20, 0.0])  # default workspace: gate at the table's far edge, y = 0


def test_grasp_first_with_the_arm_on_the_groups_side(cell):
    rules = RulePlanner()
    left = rules.decide(cell.graph([cell.group(50, (-0.2, 0.1), 0.3)]))
    right = rules.decide(cell.graph([cell.group(50, (-0.2, -0.1), 0.3)]))
    assert (left.action, left.arm) == ("grasp", "left")
    assert (right.action, right.arm) == ("grasp", "right")
    fixed = RulePlanner(RuleSettings(default_arm="right"))
    assert fixed.decide(cell.graph([cell.group(50, (-0.2, 0.1), 0.3)])).arm == "right"


def test_herd_while_far_or_loose_push_when_close_and_compact(cell):
    rules = RulePlanner(RuleSettings(near_gate_m=0.15, cohesion_threshold=0.5))
    held = TaskState(holding=("left",))
    far_compact = cell.group(50, GATE - (0.30, 0.0), 0.8)
    near_loose = cell.group(50, GATE - (0.10, 0.0), 0.3)
    near_compact = cell.group(50, GATE - (0.10, 0.0), 0.8)
    for grp, kind in ((far_compact, "herd"), (near_loose, "herd"), (near_compact, "push")):
        d = rules.decide(cell.graph([grp], held))
        assert (d.action, d.arm, d.group_index) == (kind, "left", 0), d.reason


def test_near_but_loose_group_is_pushed_once_shaping_stalls(cell):
    rules = RulePlanner(RuleSettings(cohesion_threshold=0.5, max_shaping_herds=3))
    near_loose = cell.group(50, GATE - (0.10, 0.0), 0.3)
    far_loose = cell.group(50, GATE - (0.30, 0.0), 0.3)
    for herds, grp, kind in (
        (2, near_loose, "herd"),
        (3, near_loose, "push"),
        (9, far_loose, "herd"),
    ):
        state = TaskState(
            holding=("left",), herds=herds, herds_since_check=herds, last_action="herd"
        )
        assert rules.decide(cell.graph([grp], state)).action == kind


def test_threshold_edges_follow_the_settings(cell):
    held = TaskState(holding=("right",))
    grp = cell.group(50, GATE - (0.12, 0.0), 0.55)
    assert (
        RulePlanner(RuleSettings(near_gate_m=0.13)).decide(cell.graph([grp], held)).action == "push"
    )
    assert (
        RulePlanner(RuleSettings(near_gate_m=0.11)).decide(cell.graph([grp], held)).action == "herd"
    )
    assert (
        RulePlanner(RuleSettings(cohesion_threshold=0.6)).decide(cell.graph([grp], held)).action
        == "herd"
    )


def test_outlying_group_first(cell):
    """The paper's rule 6 (``defer_below`` and ``sweep_stragglers`` off): among groups of 3
    or more, the one farthest from the gate (0.20, 0); stragglers wait, then the main one."""
    paper = RuleSettings(defer_below=0, sweep_stragglers=False)
    main = cell.group(60, (-0.05, 0.0), 0.7)  # 0.25 m from the gate
    near_sub = cell.group(8, (-0.05, 0.10), 0.5)  # 0.269 m
    far_sub = cell.group(5, (-0.30, -0.20), 0.5)  # 0.539 m
    straggler = cell.group(2, (-0.34, 0.26), 0.5)  # 0.599 m, but too small to count
    both = TaskState(holding=("left", "right"))
    d = RulePlanner(paper).decide(cell.graph([main, near_sub, far_sub, straggler], both))
    assert (d.action, d.group_index) == ("herd", 2)
    assert d.arm == "right"  # both arms hold a tool: the one on the target's side (y < 0)
    rear_main = cell.group(60, (-0.30, 0.05), 0.7)  # 0.502 m: the main group is the rearmost
    d = RulePlanner(paper).decide(cell.graph([rear_main, near_sub], both))
    assert (d.action, d.group_index, d.arm) == ("herd", 0, "left")
    only_stragglers = [cell.group(2, (0.0, 0.0), 0.5), cell.group(1, (-0.3, 0.0), 0.5)]
    d = RulePlanner(paper).decide(cell.graph(only_stragglers, both))
    assert d.group_index == 0


def test_check_after_push_then_release_then_done(cell):
    rules = RulePlanner()
    s = TaskState(holding=("left",), last_action="push", steps=5, pushes=1)
    assert rules.decide(cell.graph([cell.group(20, (0.1, 0), 0.8)], s)).action == "check"
    s = apply("check", None, s, check_count=0)
    d = rules.decide(cell.graph([], s))
    assert (d.action, d.arm) == ("release", "left")
    s = apply("release", "left", s)
    assert s.done
    assert rules.decide(cell.graph([], s)).action == DONE


def test_check_when_few_remain_and_after_n_herds(cell):
    s = TaskState(holding=("left",), last_action="herd", herds=4, herds_since_check=4, steps=5)
    few = cell.group(6, (-0.2, 0.0), 0.6)
    assert RulePlanner().decide(cell.graph([few], s)).action == "check"
    many = cell.group(60, (-0.2, 0.0), 0.6)
    assert RulePlanner().decide(cell.graph([many], s)).action == "herd"
    every = RulePlanner(RuleSettings(check_every_herds=4))
    assert every.decide(cell.graph([many], s)).action == "check"


def test_no_group_visible_means_check(cell):
    assert RulePlanner().decide(cell.graph([])).action == "check"
    s = TaskState(holding=("left",), checked_on_table=2, steps=3, last_action="check")
    assert RulePlanner().decide(cell.graph([], s)).action == "check"


def test_scripted_episode_ends_done(cell):
    """A toy world: herd moves the pile 6 cm toward the gate and tightens it, push empties
    the table. The rules go grasp, herd..., push, check, release, done."""
    centre, coh, on_table = np.array([-0.25, 0.08]), 0.3, 100
    state, rules, trace = TaskState(), RulePlanner(), []
    for _ in range(30):
        groups = [cell.group(on_table, centre, coh)] if on_table else []
        graph = cell.graph(groups, state)
        d = rules.decide(graph)
        assert decision_violations(d, graph) == ()
        trace.append(d.action)
        if d.action == DONE:
            break
        if d.action == "herd":
            centre = centre + 0.06 * (GATE - centre) / np.linalg.norm(GATE - centre)
            coh = min(0.9, coh + 0.1)
        if d.action == "push":
            on_table = 0
        state = apply(d.action, d.arm, graph.state, check_count=on_table)
    assert trace[0] == "grasp" and trace[-4:] == ["push", "check", "release", DONE]
    assert set(trace[1:-4]) == {"herd"}


def test_settings_are_validated():
    with pytest.raises(InvalidInput, match="near_gate_m"):
        RuleSettings(near_gate_m=0)
    with pytest.raises(InvalidInput, match="cohesion_threshold"):
        RuleSettings(cohesion_threshold=1.5)
    with pytest.raises(InvalidInput, match="default_arm"):
        RuleSettings(default_arm="middle")
    with pytest.raises(InvalidInput, match="few_particles"):
        RuleSettings(few_particles=-1)
    with pytest.raises(InvalidInput, match="kind"):
        make_task_planner("oracle")
    with pytest.raises(InvalidInput, match="LLM settings"):
        make_task_planner("llm")
    assert isinstance(make_task_planner("rules"), RulePlanner)


group_st = st.builds(
    lambda n, x, y, c: (n, (x, y), c),
    st.integers(1, 150),
    st.floats(-0.35, 0.19),
    st.floats(-0.27, 0.27),
    st.floats(0.0, 1.0),
)
state_st = st.builds(
    TaskState,
    holding=st.sampled_from(((), ("left",), ("right",), ("left", "right"))),
    checked_on_table=st.one_of(st.none(), st.integers(0, 5)),
    herds_since_check=st.integers(0, 6),
    last_action=st.sampled_from((None, "grasp", "herd", "push", "check", "release")),
    steps=st.integers(0, 50),
)


@settings(max_examples=80)
@given(groups=st.lists(group_st, max_size=4), state=state_st)
def test_rule_decisions_always_pass_validation(cell, groups, state):
    groups = sorted(groups, key=lambda g: -g[0])
    graph = cell.graph([cell.group(n, c, coh) for n, c, coh in groups], state)
    d = RulePlanner().decide(graph)
    assert decision_violations(d, graph) == (), (d, state)


def test_residue_beside_the_gate_is_pushed_before_the_main_group(cell):
    """A push leaves flanks by the opening: a smaller push-ready group goes through first."""
    both = TaskState(holding=("left", "right"))
    main = cell.group(60, GATE - (0.14, 0.0), 0.7)  # near and compact, 0.14 m from the gate
    flank = cell.group(6, GATE + (-0.04, 0.07), 0.8)  # 0.081 m, near and compact
    other = cell.group(4, GATE + (-0.05, -0.06), 0.9)  # 0.078 m, smaller still
    loose = cell.group(5, GATE + (-0.03, 0.06), 0.3)  # near but loose: not ready
    rules = RulePlanner(RuleSettings(clear_residue_first=True, defer_below=0))  # no deferral
    d = rules.decide(cell.graph([main, flank, other], both))
    assert (d.action, d.group_index, d.arm) == ("push", 2, "right")
    d = rules.decide(cell.graph([main, flank], both))
    assert (d.action, d.group_index, d.arm) == ("push", 1, "left")
    d = rules.decide(cell.graph([main, loose], both))
    assert (d.action, d.group_index) == ("push", 0)  # the farthest group, as before
    assert RulePlanner().decide(cell.graph([main, flank], both)).group_index == 0  # default


def test_clear_residue_first_must_be_a_bool():
    with pytest.raises(InvalidInput, match="clear_residue_first"):
        RuleSettings(clear_residue_first=1)  # type: ignore[arg-type]


def test_defer_below_leaves_small_groups_while_a_large_one_remains(cell):
    """``defer_below``: groups under it wait while one at or over it is on the table; then
    the stragglers go outlying first (groups of 3 or more, as rule 6)."""
    both = TaskState(holding=("left", "right"))
    main = cell.group(60, (-0.05, 0.0), 0.7)  # 0.25 m from the gate
    mid = cell.group(12, (-0.05, 0.12), 0.5)  # 0.275 m, at the threshold: counts as large
    small = cell.group(8, (-0.30, -0.20), 0.5)  # 0.539 m, the farthest, but small
    tiny = cell.group(4, (-0.20, 0.20), 0.5)  # 0.447 m
    rules = RulePlanner(RuleSettings(defer_below=12))
    assert rules.decide(cell.graph([main, mid, small, tiny], both)).group_index == 1
    assert rules.decide(cell.graph([main, small, tiny], both)).group_index == 0
    # no large group left: the outlying straggler group first, not the largest
    assert rules.decide(cell.graph([small, tiny], both)).group_index == 0
    assert rules.decide(cell.graph([tiny, small], both)).group_index == 1
    # off: the farthest group of 3 or more (the paper's rule 6); the default defers below 10
    off = RulePlanner(RuleSettings(defer_below=0))
    assert off.decide(cell.graph([main, mid, small, tiny], both)).group_index == 2
    assert RuleSettings().defer_below == 10
    assert RulePlanner().decide(cell.graph([main, mid, small, tiny], both)).group_index == 1


def test_defer_below_must_be_a_count():
    with pytest.raises(InvalidInput, match="defer_below"):
        RuleSettings(defer_below=-1)
