"""The scene knowledge graph: nodes, relations, JSON round trip and the text grounding."""

import json

import numpy as np
import pytest

from planner.errors import InvalidInput
from planner.scene import scene_from_particles
from planner.tasks.grounding import grounding_text
from planner.tasks.knowledge_graph import from_json, observe, to_json
from planner.tasks.state import TaskState


def hex_pile(n_side, centre, r):
    """Touching discs on a hexagonal lattice: one group (test geometry, not the code's)."""
    pts = []
    for i in range(n_side):
        for j in range(n_side):
            pts.append([centre[0] + 2 * r * (i + 0.5 * (j % 2)), centre[1] + np.sqrt(3) * r * j])
    return np.array(pts)


def test_graph_from_a_real_scene(workspace):
    r = workspace.particle_radius_m
    a = hex_pile(6, (-0.25, 0.05), r)  # 36 particles, left side, far
    b = hex_pile(3, (0.10, -0.12), r)  # 9 particles, right side, near the gate
    scene = scene_from_particles(np.vstack([a, b]), r)
    state = TaskState(holding=("left",), seen_initial=100)
    g = observe(scene, workspace, state, candidates=[a[:2], b[:3]], rule_choice=1)
    groups = g.groups
    assert [x.particle_count for x in groups] == [36, 9]
    for grp, pts in zip(groups, (a, b), strict=True):
        # the centroid is the contour's; the lattice's mean is within a particle radius of it
        assert np.linalg.norm(np.array(grp.centroid) - pts.mean(axis=0)) < 2 * r
        expected = np.linalg.norm(np.array(grp.centroid) - np.array([workspace.table_x[1], 0.0]))
        assert grp.distance_to_gate_m == pytest.approx(expected)
        assert 0.0 <= grp.cohesiveness <= 1.0
    assert (groups[0].side, groups[1].side) == ("left", "right")
    assert g.particles_on_table == 45
    assert g.seen_initial == 100 and g.delivered_estimate == 55  # 100 seen first, 45 now
    assert g.state.particles_on_table == 45
    rel = {r: set(g.relations(r)) for r in ("holds", "on", "near", "herds", "toward")}
    assert ("arm:left", "tool:left") in rel["holds"]
    assert ("tool:right", "rack:right") in rel["on"]
    assert ("tool:left", "rack:left") not in rel["on"]
    assert ("group:0", "table") in rel["on"] and ("group:1", "table") in rel["on"]
    near = groups[1].distance_to_gate_m <= 0.15
    assert (("group:1", "gate") in rel["near"]) == near
    assert ("group:0", "gate") not in rel["near"]
    assert g.trajectory_count == 2
    np.testing.assert_allclose(g.trajectory_starts, [a[0], b[0]])
    trajs = g.trajectories
    np.testing.assert_allclose(trajs[1].points, b[:3])
    assert trajs[0].length_m == pytest.approx(np.linalg.norm(a[1] - a[0]))
    assert [t.rule_choice for t in trajs] == [False, True] and g.rule_trajectory == 1
    assert rel["herds"] == {("trajectory:0", "group:0"), ("trajectory:1", "group:0")}


def test_json_round_trip_keeps_everything(cell):
    g = cell.graph(
        [cell.group(30, (-0.1, 0.02), 0.4), cell.group(4, (0.0, -0.2), 0.2)],
        TaskState(holding=("right",), herds=2, last_action="herd", steps=3, seen_initial=44),
        candidates=[np.array([[-0.2, 0.0], [0.2, 0.0]])],
    )
    text = json.dumps(to_json(g))
    back = from_json(json.loads(text))
    assert back.state == g.state
    assert back.groups == g.groups
    assert grounding_text(back) == grounding_text(g)
    assert sorted(back.graph.edges(data="relation")) == sorted(g.graph.edges(data="relation"))


def test_from_json_rejects_garbage():
    with pytest.raises(InvalidInput, match="schema"):
        from_json({"nodes": []})
    with pytest.raises(InvalidInput):
        from_json(
            {
                "graph": {"schema": "sheepdog-odkg/2", "task": {"holding": ["x"]}},
                "nodes": [],
                "edges": [],
                "directed": True,
                "multigraph": False,
            }
        )


def test_grounding_mentions_what_the_llm_needs(cell):
    g = cell.graph(
        [cell.group(30, (-0.1, 0.02), 0.42)],
        TaskState(holding=("left",), checked_on_table=31, steps=4, last_action="check"),
    )
    text = grounding_text(g)
    assert "The left arm holds its T-tool." in text
    assert "right rack" in text
    assert "group 0 (main): 30 particles" in text
    assert "0.301 m from the gate" in text  # |(-0.1, 0.02) - (0.2, 0)| = 0.30067
    assert "cohesiveness 0.42" in text
    assert "counted 31" in text


def test_observe_rejects_bad_input(cell, workspace):
    scene = cell.scene(cell.group(5, (0, 0), 0.5))
    with pytest.raises(InvalidInput, match="on_table"):
        observe(scene, workspace, TaskState(), on_table=-3)
    with pytest.raises(InvalidInput, match="near_m"):
        observe(scene, workspace, TaskState(), near_m=float("nan"))
    pixel = cell.scene(cell.group(5, (0, 0), 0.5))
    pixel.frame = "pixel"
    with pytest.raises(InvalidInput, match="table-frame"):
        observe(pixel, workspace, TaskState())
    with pytest.raises(InvalidInput, match="NaN"):
        observe(cell.scene(cell.group(5, (np.nan, 0), 0.5)), workspace, TaskState())
    with pytest.raises(InvalidInput, match="candidate"):
        observe(scene, workspace, TaskState(), candidates=[[[0, 0]]])
