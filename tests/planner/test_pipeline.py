"""plan_motion / plan_scene: candidate choice, herd segment, push path, refined and verified."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString

from planner.action_tree import TreeSettings
from planner.errors import InvalidAction, InvalidInput
from planner.mpc import MPCRefiner, MPCSettings
from planner.pipeline import align_to_gate, group_order, plan_motion, plan_scene
from planner.scene import scene_from_particles
from planner.workspace import default_workspace

WS = default_workspace()
R = WS.particle_radius_m


def hex_patch(x0: float, y0: float, cols: int, rows: int) -> np.ndarray:
    pitch = 2.1 * R
    pts = [
        [x0 + i * pitch + (j % 2) * pitch / 2, y0 + j * pitch * math.sqrt(3) / 2]
        for i in range(cols)
        for j in range(rows)
    ]
    return np.array(pts)


@pytest.fixture(scope="module")
def refiner() -> MPCRefiner:
    r = MPCRefiner(MPCSettings(deadline_s=30.0))
    r.warm_up()
    return r


@pytest.fixture(scope="module")
def group():
    return scene_from_particles(hex_patch(-0.22, -0.05, 8, 7), R).main_group


def wall_clearance(states: np.ndarray) -> float:
    th = states[:, 2]
    n = np.column_stack([-np.sin(th), np.cos(th)]) * WS.tool_length_m / 2
    tracks = [states[:, :2], states[:, :2] + n, states[:, :2] - n]
    return min(LineString(t).distance(LineString(w)) for t in tracks for w in WS.walls)


def test_herd_plan(group, refiner):
    plan = plan_motion(group, WS, "herd", refiner=refiner)
    assert plan.action == "herd"
    assert len(plan.candidates) == plan.tree.farthest_points.shape[0]
    for p, traj in zip(plan.tree.farthest_points, plan.candidates, strict=True):
        assert np.allclose(traj[0], p) and np.allclose(traj[-1], WS.gate)
    chosen = plan.candidates[plan.selected]
    # the chosen candidate starts at the point farthest from the gate (cohesive group)
    assert group.cohesion.cohesiveness >= 0.5
    far = np.linalg.norm(plan.tree.farthest_points - WS.gate, axis=1)
    assert plan.selected == int(np.argmax(far))
    # herd = the first two waypoints, the first moved back by the stand-off along the segment
    assert plan.path.shape == (2, 2)
    assert np.allclose(plan.path[1], chosen[1])
    d = (chosen[1] - chosen[0]) / np.linalg.norm(chosen[1] - chosen[0])
    assert np.allclose(plan.path[0], chosen[0] - 2 * R * d)
    assert plan.refined.status == "optimal"
    assert np.allclose(plan.refined.states[0, :2], plan.path[0])
    assert plan.refined.states[0, 2] == pytest.approx(math.atan2(d[1], d[0]))
    assert np.linalg.norm(plan.refined.states[-1, :2] - plan.path[1]) < 5e-3


def test_push_plan_goes_through_the_gate(group, refiner):
    plan = plan_motion(group, WS, "push", refiner=refiner)
    chosen = plan.candidates[plan.selected]
    # The candidate's waypoints up to 5 cm before the gate, then the gate's axis, the gate
    # and 4 radii beyond it.
    far = chosen[:-1][chosen[:-1, 0] < WS.gate_x - 0.05]
    assert np.allclose(plan.path[1 : len(far)], far[1:])
    assert np.allclose(plan.path[-3], WS.gate - 0.05 * WS.gate_direction)
    assert np.allclose(plan.path[-2], WS.gate)
    assert np.allclose(plan.path[-1], WS.gate + 4 * R * WS.gate_direction)
    out = plan.refined
    assert out.status == "optimal"
    assert out.states[-1, 0] > WS.gate_x
    assert wall_clearance(out.states) >= refiner.settings.clearance_m - 1e-4


def test_align_to_gate_makes_the_last_run_straight_along_the_gate_direction():
    traj = np.array([[-0.2, 0.1], [0.0, 0.05], [0.17, 0.02], [0.2, 0.0]])
    out = align_to_gate(traj, WS.gate, WS.gate_direction, 0.05)
    # (0.17, 0.02) lies within 5 cm of the gate plane: dropped for the axis point (0.15, 0).
    assert np.allclose(out, [[-0.2, 0.1], [0.0, 0.05], [0.15, 0.0], [0.2, 0.0]])
    assert np.array_equal(align_to_gate(traj, WS.gate, WS.gate_direction, 0.0), traj)
    with pytest.raises(InvalidInput):
        align_to_gate(traj, WS.gate, WS.gate_direction, -1.0)


def test_low_cohesion_selects_by_distance_from_the_centroid(refiner):
    pts = np.vstack([hex_patch(-0.15, -0.03, 5, 5), [[-0.1, 0.16], [-0.11, 0.17]]])
    g = scene_from_particles(pts, R).main_group
    ts = TreeSettings(cohesion_threshold=1.0)  # force the "low cohesion" rule
    plan = plan_motion(g, WS, "herd", tree_settings=ts, refiner=refiner)
    dist = np.linalg.norm(plan.tree.farthest_points - g.centroid, axis=1)
    assert plan.selected == int(np.argmax(dist))


def test_explicit_start_and_several_groups(refiner):
    near = hex_patch(0.0, -0.03, 4, 4)
    far = hex_patch(-0.3, 0.1, 4, 4)
    scene = scene_from_particles(np.vstack([near, far, hex_patch(-0.1, -0.2, 5, 5)]), R)
    assert len(scene.groups) == 3
    order = group_order(scene.groups, WS.gate)
    dists = [np.linalg.norm(g.centroid - WS.gate) for g in scene.groups]
    assert order[0] == int(np.argmax(dists))
    plan = plan_scene(scene, WS, "herd", refiner=refiner, start=[-0.33, 0.12, 0.0])
    assert np.allclose(plan.refined.states[0], [-0.33, 0.12, 0.0])
    first = scene.groups[order[0]]
    for p in plan.tree.farthest_points:
        assert np.min(np.linalg.norm(first.particles - p, axis=1)) < 1e-12


def test_bad_requests(group, refiner):
    with pytest.raises(InvalidAction):
        plan_motion(group, WS, "grasp", refiner=refiner)
    with pytest.raises(InvalidAction):
        plan_motion(group, WS, "herd", refiner=refiner, herd_step=99)
    with pytest.raises(InvalidInput):
        plan_motion(group, WS, "herd", refiner=refiner, start=[0.0, math.nan, 0.0])
    with pytest.raises(InvalidInput):
        plan_motion(group, WS, "push", refiner=refiner, push_overshoot_m=-0.1)
    # a group straddling the gate point
    straddle = scene_from_particles(hex_patch(0.15, -0.04, 8, 6), R).main_group
    with pytest.raises(InvalidInput, match="inside"):
        plan_motion(straddle, WS, "herd", refiner=refiner)
