"""The executable timed stroke: its value, the path rules, the timing and the planner.

``plan_stroke(motion, scene, tool, workspace, settings)`` is the one place a herd/push path
becomes what an executor runs (the twin's kinematic tools, the twin's arms, or the UR3s).
"""

from planner.stroke.plan import all_particles, plan_stroke, runs_on
from planner.stroke.value import PARTS, Part, Stroke, StrokeKind, StrokeSettings, ToolState

__all__ = [
    "PARTS",
    "Part",
    "Stroke",
    "StrokeKind",
    "StrokeSettings",
    "ToolState",
    "all_particles",
    "plan_stroke",
    "runs_on",
]
