"""The rules' end phase: no check while the image shows what is left (``skip_checks_below``),
and the straggler whose straight push sweeps the most (``sweep_stragglers``,
``sweep_cover``), on closed-form layouts in the default cell (gate at (0.20, 0))."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidInput
from planner.tasks.endgame import sweep_cover
from planner.tasks.knowledge_graph import GroupNode
from planner.tasks.rules import RulePlanner, RuleSettings, end_phase, target_group
from planner.tasks.state import TaskState
from planner.tasks.validation import decision_violations

GATE = np.array([0.20, 0.0])
BOTH = TaskState(holding=("left", "right"))


def after_push(seen_initial=100):
    """Both tools held, a push just ran, no check since."""
    return TaskState(holding=("left", "right"), seen_initial=seen_initial, last_action="push",
                     pushes=3, steps=12)  # fmt: skip


def node(index, count, centroid, gate=GATE):
    c = np.asarray(centroid, dtype=float)
    return GroupNode(index, count, (float(c[0]), float(c[1])), 0.9, 1.0, 0.9,
                     float(np.hypot(*(gate - c))), 1e-4, "left", False)  # fmt: skip


# -- skip_checks_below ------------------------------------------------------------------------
def test_off_a_push_is_followed_by_a_check(cell):
    """The paper's sequence (``skip_checks_below=0``); the default skips it from half on."""
    straggler = cell.group(2, (-0.20, 0.10), 0.95)
    off = RulePlanner(RuleSettings(skip_checks_below=0.0))
    assert off.decide(cell.graph([straggler], after_push())).action == "check"
    assert RuleSettings().skip_checks_below == 0.5
    on = RulePlanner(RuleSettings(push_small_below=0))
    assert on.decide(cell.graph([straggler], after_push())).action == "herd"


def test_in_the_end_phase_a_visible_group_is_pushed_without_a_check(cell):
    rules = RulePlanner(RuleSettings(skip_checks_below=0.5, push_small_below=0))
    near = cell.group(2, GATE - (0.10, 0.0), 0.95)  # near and compact: push
    far = cell.group(2, GATE - (0.45, 0.0), 0.95)  # far: herd
    for grp, kind in ((near, "push"), (far, "herd")):
        graph = cell.graph([grp], after_push())
        d = rules.decide(graph)
        assert (d.action, d.group_index) == (kind, 0), d.reason
        assert decision_violations(d, graph) == ()
    # 50 of 100 on the table is the end phase (at most half), 51 is not
    assert rules.decide(cell.graph([cell.group(50, GATE - (0.10, 0), 0.8)],
                                   after_push())).action == "push"  # fmt: skip
    assert rules.decide(cell.graph([cell.group(51, GATE - (0.10, 0), 0.8)],
                                   after_push())).action == "check"  # fmt: skip


def test_few_particles_skip_the_vision_check_too_but_not_with_nothing_seen(cell):
    rules = RulePlanner(RuleSettings(skip_checks_below=0.5, few_particles=10, push_small_below=0))
    after_herd = TaskState(holding=("left",), seen_initial=100, last_action="herd", herds=4)
    grp = cell.group(3, GATE - (0.40, 0.0), 0.9)
    off = RulePlanner(RuleSettings(skip_checks_below=0.0))
    assert off.decide(cell.graph([grp], after_herd)).action == "check"
    assert rules.decide(cell.graph([grp], after_herd)).action == "herd"
    # no group seen but 2 counted: the check (its sensitive pass) comes first
    assert rules.decide(cell.graph([], after_push(), on_table=2)).action == "check"
    # nothing seen at all: the check, and only a check's 0 ends the task
    d = rules.decide(cell.graph([], after_push(), on_table=0))
    assert d.action == "check"


def test_end_phase_needs_a_first_count_and_the_setting(cell):
    on = RuleSettings(skip_checks_below=0.25)
    grp = cell.group(25, GATE - (0.3, 0.0), 0.8)
    assert end_phase(cell.graph([grp], TaskState(seen_initial=100)), on)
    assert not end_phase(cell.graph([grp], TaskState(seen_initial=99)), on)
    off = RuleSettings(skip_checks_below=0.0)
    assert not end_phase(cell.graph([grp], TaskState(seen_initial=100)), off)
    # the first observation sets seen_initial to its own count: 25 of 25 is not <= 25 %
    assert not end_phase(cell.graph([grp], TaskState()), on)


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), True, "0.5"])
def test_skip_checks_below_must_be_a_fraction(bad):
    with pytest.raises(InvalidInput, match="skip_checks_below"):
        RuleSettings(skip_checks_below=bad)


# -- sweep_cover / sweep_stragglers ------------------------------------------------------------
def test_sweep_cover_counts_the_groups_in_the_corridor_ahead():
    target = node(0, 1, (-0.30, 0.0))  # 0.50 m straight behind the gate
    on_line = node(1, 2, (-0.10, 0.03))  # s = 0.20, lateral 0.03 <= 0.035
    wide = node(2, 2, (-0.10, 0.04))  # lateral 0.04 > 0.035
    behind = node(3, 2, (-0.35, 0.0))  # s = -0.05
    beyond = node(4, 2, (0.25, 0.0))  # s = 0.55 > 0.50
    groups = (target, on_line, wide, behind, beyond)
    assert sweep_cover(target, groups, GATE, 0.035) == 1 + 2
    assert sweep_cover(target, groups, GATE, 0.045) == 1 + 2 + 2
    # from the side: (0.0, 0.30) runs along (0.2, -0.3)/0.3606; (0.1, 0.15) lies on it
    side = node(5, 1, (0.0, 0.30))
    on_diagonal = node(6, 1, (0.10, 0.15))
    assert sweep_cover(side, (side, on_diagonal, target), GATE, 0.01) == 2


def test_one_stroke_covers_two_stragglers_on_a_line_to_the_gate(cell):
    """Two stragglers in line with the gate: the rear one's push carries the front one; the
    default works on the main group (the front pair) and leaves the rear one for later."""
    front = cell.group(2, (-0.05, 0.00), 0.95)  # the main group (largest first)
    rear = cell.group(1, (-0.30, 0.01), 0.95)  # 0.25 m behind, 1 cm off the line
    aside = cell.group(1, (-0.10, 0.20), 0.95)
    graph = cell.graph([front, rear, aside], BOTH)
    assert RulePlanner(RuleSettings(sweep_stragglers=False)).decide(graph).group_index == 0
    assert RuleSettings().sweep_stragglers
    sweep = RulePlanner(RuleSettings(sweep_stragglers=True))
    d = sweep.decide(graph)
    assert d.group_index == 1 and d.action == "herd"  # 0.50 m from the gate: far
    assert decision_violations(d, graph) == ()
    # no gate given: the old choice
    assert target_group(graph.groups, sweep.settings).index == 0
    # a group of 3 or more on the table: the rules' own choice, not the sweep
    big = cell.group(3, (-0.05, 0.15), 0.9)
    assert sweep.decide(cell.graph([big, front, rear], BOTH)).group_index == 0


def test_sweep_ties_go_to_the_straggler_farthest_from_the_gate(cell):
    a = cell.group(1, (0.0, 0.25), 0.95)  # 0.32 m
    b = cell.group(1, (-0.20, -0.25), 0.95)  # 0.47 m, nothing ahead of either
    sweep = RulePlanner(RuleSettings(sweep_stragglers=True))
    assert sweep.decide(cell.graph([a, b], BOTH)).group_index == 1
    assert (
        RulePlanner(RuleSettings(sweep_stragglers=False))
        .decide(cell.graph([a, b], BOTH))
        .group_index
        == 0
    )


@pytest.mark.parametrize("bad", [0.0, -0.01, float("inf"), True])
def test_sweep_half_width_must_be_a_length(bad):
    with pytest.raises(InvalidInput, match="sweep_half_width_m"):
        RuleSettings(sweep_half_width_m=bad)
    with pytest.raises(InvalidInput, match="sweep_stragglers"):
        RuleSettings(sweep_stragglers=1)  # type: ignore[arg-type]


coord = st.floats(-0.4, 0.4, allow_nan=False)
layouts = st.lists(st.tuples(st.integers(1, 2), coord, coord), min_size=1, max_size=8)


SYMMETRIES = (
    lambda p: np.array([-p[1], p[0]]),  # quarter turns and the mirror y -> -y: exact in floats
    lambda p: np.array([-p[0], -p[1]]),
    lambda p: np.array([p[1], -p[0]]),
    lambda p: np.array([p[0], -p[1]]),
)


@settings(max_examples=60, deadline=None)
@given(layouts, st.sampled_from(range(len(SYMMETRIES))))
def test_sweep_cover_is_invariant_under_the_cells_symmetries(layout, which):
    """Turning or mirroring the gate and every centroid together keeps every cover."""
    f = SYMMETRIES[which]
    gate2 = f(GATE)
    groups = tuple(node(i, n, (x, y)) for i, (n, x, y) in enumerate(layout))
    moved = tuple(node(i, n, f(np.array([x, y])), gate2) for i, (n, x, y) in enumerate(layout))
    for g, m in zip(groups, moved, strict=True):
        assert sweep_cover(m, moved, gate2, 0.035) == sweep_cover(g, groups, GATE, 0.035)


@settings(max_examples=60, deadline=None)
@given(layouts)
def test_the_sweep_target_covers_at_least_as_much_as_any_straggler(layout):
    groups = tuple(node(i, n, (x, y)) for i, (n, x, y) in enumerate(layout))
    opts = RuleSettings(sweep_stragglers=True, min_group_particles=3)
    chosen = target_group(groups, opts, GATE)
    assert chosen is not None
    covers = [sweep_cover(g, groups, GATE, opts.sweep_half_width_m) for g in groups]
    assert sweep_cover(chosen, groups, GATE, opts.sweep_half_width_m) == max(covers)
    total = sum(g.particle_count for g in groups)
    assert all(g.particle_count <= cv <= total for g, cv in zip(groups, covers, strict=True))


# -- push_small_below -------------------------------------------------------------------------
def test_a_small_compact_group_far_away_is_pushed_in_the_end_phase(cell):
    opts = dict(skip_checks_below=0.5, push_small_below=10)
    far_small = cell.group(6, GATE - (0.45, 0.0), 0.8)
    graph = cell.graph([far_small], after_push())
    d = RulePlanner(RuleSettings(**opts)).decide(graph)
    assert (d.action, d.group_index) == ("push", 0), d.reason
    assert decision_violations(d, graph) == ()
    assert RuleSettings().push_small_below == 10
    assert RulePlanner().decide(graph).action == "push"
    # off, or at the threshold, or loose, or before the end phase: herded as the rules say
    off = RuleSettings(skip_checks_below=0.5, push_small_below=0)
    assert RulePlanner(off).decide(graph).action == "herd"
    ten = cell.graph([cell.group(10, GATE - (0.45, 0.0), 0.8)], after_push())
    assert RulePlanner(RuleSettings(**opts)).decide(ten).action == "herd"
    loose = cell.graph([cell.group(6, GATE - (0.45, 0.0), 0.3)], after_push())
    assert RulePlanner(RuleSettings(**opts)).decide(loose).action == "herd"
    early = cell.graph([far_small], after_push(seen_initial=11))  # 6 of 11: not the end
    assert RulePlanner(RuleSettings(**opts)).decide(early).action == "check"


def test_push_small_below_must_be_a_count():
    with pytest.raises(InvalidInput, match="push_small_below"):
        RuleSettings(push_small_below=-1)
