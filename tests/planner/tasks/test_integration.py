"""The task planner with the real scene, action tree and knowledge graph: scene -> graph with
candidates -> decision -> action value with the chosen candidate's path."""

import numpy as np
import pytest

from planner.action_tree import (
    TreeSettings,
    build_action_tree,
    candidate_trajectories,
    select_farthest_points,
)
from planner.errors import InvalidAction
from planner.scene import scene_from_particles
from planner.tasks.actions import Herd, action_from_dict, action_to_dict
from planner.tasks.base import decision_to_action
from planner.tasks.knowledge_graph import observe
from planner.tasks.rules import RulePlanner
from planner.tasks.state import TaskState
from planner.tasks.validation import decision_violations


def test_scene_to_action(workspace):
    rng = np.random.default_rng(3)
    r = workspace.particle_radius_m
    # a loose scatter on the left half, far from the gate: the rules must herd it
    pts = []
    while len(pts) < 40:
        p = rng.uniform([-0.30, 0.0], [-0.10, 0.15])
        if all(np.linalg.norm(p - q) > 2.2 * r for q in pts):
            pts.append(p)
    scene = scene_from_particles(np.array(pts), r)
    state = TaskState(holding=("left",))
    plain = observe(scene, workspace, state)
    d = RulePlanner().decide(plain)
    target = scene.groups[d.group_index]
    gate = workspace.gate
    points = select_farthest_points(target, gate, TreeSettings(), workspace.tool_length_m)
    candidates = candidate_trajectories(build_action_tree(points, gate))
    graph = observe(scene, workspace, state, candidates=candidates, candidates_group=d.group_index)
    d = RulePlanner().decide(graph)
    assert d.action == "herd" and d.arm == "left"
    assert decision_violations(d, graph) == ()
    assert graph.trajectory_count == len(candidates)
    np.testing.assert_allclose(graph.trajectory_starts, [c[0] for c in candidates])
    action = decision_to_action(d, candidates=candidates)
    assert isinstance(action, Herd)
    np.testing.assert_allclose(action.path[-1], gate)  # candidates end at the gate
    back = action_from_dict(action_to_dict(action))
    np.testing.assert_array_equal(back.path, action.path)


def test_candidate_set_is_what_plan_motion_chooses_from(workspace):
    """The graph's candidates are plan_motion's: the same trajectories, the rule's choice is
    its default selection, and ``selected=j`` makes the herd follow candidate j."""
    from planner.mpc import MPCRefiner
    from planner.pipeline import plan_motion
    from planner.tasks.candidates import candidate_set

    rng = np.random.default_rng(5)
    pts = rng.normal(scale=0.025, size=(50, 2)) + [-0.2, 0.04]
    scene = scene_from_particles(pts, workspace.particle_radius_m)
    group = scene.groups[0]
    tree = TreeSettings(k=4)
    cands = candidate_set(group, workspace, tree, group_index=0)
    refiner = MPCRefiner()
    default = plan_motion(group, workspace, "herd", tree, refiner)
    assert len(cands) == len(default.candidates) >= 2
    for a, b in zip(cands.trajectories, default.candidates, strict=True):
        np.testing.assert_array_equal(a, b)
    assert cands.rule_choice == default.selected
    other = (cands.rule_choice + 1) % len(cands)
    chosen = plan_motion(group, workspace, "herd", tree, refiner, selected=other)
    assert chosen.selected == other
    # a herd covers waypoints 0 -> 1 of its candidate (the start pulled back by the stand-off)
    np.testing.assert_allclose(chosen.path[-1], cands.trajectories[other][1])
    with pytest.raises(InvalidAction, match="selected"):
        plan_motion(group, workspace, "herd", tree, refiner, selected=len(cands))
