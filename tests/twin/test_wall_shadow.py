"""A candy in a gate wall's shadow (against the wall's face, beside it): a square push cannot
reach it without touching the wall, so it was pushed 25 times in a row without moving
(development seed 0, arms mode); the herd strategy slides it out along the wall instead."""

from __future__ import annotations

import numpy as np
import pytest

from planner.scene import scene_from_particles
from planner.strategies.base import MotionRequest
from planner.strategies.paths import along_wall
from planner.stroke import ToolState, plan_stroke
from planner.stroke.rules import allowed_region, crossbar_clearance, densify
from planner.workspace import default_workspace

WS = default_workspace()
FACE = WS.gate_x - WS.wall_thickness_m / 2
HUGGER = np.array([[FACE - WS.particle_radius_m, -0.10]])  # touching the right wall's face


def test_along_wall_only_for_particles_that_all_hug_one_wall():
    path, heads = along_wall(HUGGER, WS)
    assert np.all(path[:, 0] < FACE) and np.allclose(heads, 0.0)  # crossbar parallel to it
    assert path[0, 1] < HUGGER[0, 1] < -WS.gate_opening_m / 2 < path[1, 1] < 0  # to the opening
    mirrored = along_wall(HUGGER * [1, -1], WS)
    assert mirrored is not None and mirrored[0][1, 1] > 0
    for pts in (
        np.array([[0.0, 0.0]]),  # in the open
        np.array([[FACE - 0.005, -0.03]]),  # in front of the opening, not beside a wall
        np.vstack([HUGGER, [[0.0, -0.1]]]),  # one of them does not hug
        np.vstack([HUGGER, HUGGER * [1, -1]]),  # two walls
    ):
        assert along_wall(pts, WS) is None


def test_the_herd_strategy_sweeps_a_wall_hugger_with_a_stroke_clear_of_the_walls():
    from planner.loop.setup import make_planning

    strategy = make_planning(WS, seed=0).strategy
    scene = scene_from_particles(HUGGER, WS.particle_radius_m, min_particles=1)
    motion = strategy.plan(MotionRequest("push", "right", scene, scene.groups[0]))
    stroke = plan_stroke(motion, scene, ToolState(None, True), WS)
    slide = stroke.poses[np.array([p == "stroke" for p in stroke.parts])]
    for x, y, _, yaw in slide:
        assert crossbar_clearance(np.array([x, y]), yaw, WS.walls, WS.tool_length_m) >= 0.007
    assert np.all(allowed_region(densify(slide[:, :2], 0.005), WS, 0.03))
    assert slide[-1, 1] > -WS.gate_opening_m / 2  # ends in front of the opening


@pytest.mark.parametrize("mode", ["kinematic"])
def test_the_sweep_carries_the_candy_out_of_the_wall_shadow(make_cell, mode):
    from planner.strategies.base import Motion
    from planner.tasks.actions import Grasp

    cell = make_cell(mode=mode)
    cell.reset(seed=0)
    c, ids = cell.client, cell._world.particles
    for k, b in enumerate(ids):  # every other candy out of the way, in the box
        c.resetBasePositionAndOrientation(int(b), [0.28, -0.1 + 0.003 * k, -0.05], [0, 0, 0, 1])
    body = int(ids[0])
    c.resetBasePositionAndOrientation(body, [*HUGGER[0], WS.particle_radius_m + 1e-4], [0, 0, 0, 1])
    cell.step(Grasp("right"))
    path, heads = along_wall(HUGGER, WS)
    motion = Motion("push", "right", path, headings=heads, touchdown=True)
    cell.step(plan_stroke(motion, None, ToolState(None, True), WS))
    x, y, z = c.getBasePositionAndOrientation(body)[0]
    assert z > 0 and y > -WS.gate_opening_m / 2  # out of the shadow, in front of the opening
