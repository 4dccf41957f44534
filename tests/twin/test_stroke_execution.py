"""The twin executes a planned stroke as it is: while the tool is on the table, every
measured tooltip position lies on the planned slide and every planned pose is visited, within
0.5 mm, and the slide takes the planned time.

The tooltip is measured after every physics step. The constraint-driven tool trails its
target by a few physics steps (a first-order lag of about 5 steps, 28 ms), so the test
compares paths (measured positions against the planned polyline and back) and durations, not
positions at equal times.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.strategies.paths import make_motion
from planner.stroke import StrokeSettings, ToolState, plan_stroke
from planner.tasks.actions import Grasp
from planner.workspace import default_workspace

WS = default_workspace()
TOL_M = 0.5e-3


def _record_tool(cell, arm, monkeypatch):
    """Patch the cell's physics stepping (before ``reset``, which hands it to the rig) to
    record the tool pose after every step."""
    seen: list[np.ndarray] = []
    step = cell._step_physics

    def recording(n: int = 1) -> None:
        for _ in range(n):
            step(1)
            if cell._rig is not None:
                seen.append(cell._rig.pose(arm).copy())

    monkeypatch.setattr(cell, "_step_physics", recording)
    return seen


def _distance_to_polyline(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance (n,) of 3-D points to a 3-D polyline (m, 3), by projection on each segment."""
    d = np.full(points.shape[0], np.inf)
    for a, b in zip(poly[:-1], poly[1:], strict=True):
        ab = b - a
        t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
        d = np.minimum(d, np.linalg.norm(points - (a + t[:, None] * ab), axis=1))
    return d


@pytest.mark.parametrize(
    ("mode", "arm", "side"),
    [("kinematic", "right", 1.0), ("arms", "right", -1.0), ("arms", "left", 1.0)],
)
def test_executed_tool_path_equals_the_planned_stroke(make_cell, monkeypatch, mode, arm, side):
    """In both modes (in ``arms`` mode by the UR3 that holds the tool, on its own side)."""
    cell = make_cell(mode=mode, layout="blob")
    seen = _record_tool(cell, arm, monkeypatch)
    cell.reset(seed=3)
    cell.step(Grasp(arm))
    # a herding path clear of the pile, turning through 90 degrees
    path = np.array([[-0.05, 0.20], [0.05, 0.20], [0.10, 0.15], [0.10, 0.08]]) * [1.0, side]
    settings = StrokeSettings()
    stroke = plan_stroke(make_motion("push", arm, path), None, ToolState(None), WS, settings)
    before = len(seen)
    cell.step(stroke)
    measured = np.array(seen[before:])
    on_table = measured[measured[:, 2] < settings.work_z_m + 0.5e-3]
    slide = stroke.poses[[i for i, p in enumerate(stroke.parts) if p == "stroke" or i == 1]]
    assert slide.shape[0] == path.shape[0] + 1  # the lowered pose (behind path[0]), the path
    off = _distance_to_polyline(on_table[:, :3], slide[:, :3])
    assert off.max() < TOL_M, f"the tool left the planned slide by {off.max() * 1e3:.2f} mm"
    # every planned point of the slide is visited (the corners and both ends included)
    dense = np.vstack([a + np.linspace(0, 1, 50)[:, None] * (b - a)
                       for a, b in zip(slide[:-1, :3], slide[1:, :3], strict=True)])  # fmt: skip
    missed = _distance_to_polyline(dense, on_table[:, :3])
    assert missed.max() < TOL_M, f"a planned pose was missed by {missed.max() * 1e3:.2f} mm"
    # the headings follow the plan along the path: at the end of the turn the yaw is -+90 deg
    assert on_table[-1, 3] == pytest.approx(stroke.poses[-1, 3], abs=0.01)
    # the slide takes the planned time, plus at most the arrival holds at touch-down and
    # lift-off (the trailing tool reaches each part's last pose before the next part)
    from twin.tools import SETTLE_STEPS

    t_slide = stroke.times[-2] - stroke.times[1]  # lowered -> last pose on the table
    dt = cell.config.physics.time_step_s
    executed = on_table.shape[0] * dt
    assert t_slide - 2 * dt <= executed <= t_slide + 2 * SETTLE_STEPS * dt
