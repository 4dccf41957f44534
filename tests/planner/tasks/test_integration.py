"""The task planner with the real scene, action tree and knowledge graph: scene -> graph with
candidates -> decision -> action value with the chosen candidate's path."""

import numpy as np

from planner.action_tree import (
    TreeSettings,
    build_action_tree,
    candidate_trajectories,
    select_farthest_points,
)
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
