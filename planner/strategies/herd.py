"""``herd``: the paper's method (Sec. II-A/B): action-tree candidates, herd segment by segment,
push when the group is close and compact, every motion refined by the MPC.

The task planner decides between herd and push; this strategy follows it. A herd moves the
tooltip between two consecutive waypoints of the chosen candidate ("the tool moves between
two waypoints at a time"); a push follows the whole candidate to the gate and through it.
A group whose outline encloses the gate (spread along both gate walls) has no tree; it is
swept straight at the gate from behind its outermost particle (``paths.sweep_to_gate``).
"""

from __future__ import annotations

from typing import ClassVar

from planner.errors import GateInsideGroup
from planner.pipeline import plan_motion
from planner.strategies.base import Motion, MotionRequest, Strategy
from planner.strategies.paths import motion_from_plan, sweep_to_gate


class HerdStrategy(Strategy):
    """The paper's herding strategy."""

    name: ClassVar[str] = "herd"

    def plan(self, request: MotionRequest) -> Motion:
        kind = request.kind
        try:
            plan = plan_motion(
                request.group, self.ctx.workspace, kind, self.ctx.tree, self.ctx.refiner
            )
        except GateInsideGroup:
            return sweep_to_gate(request.group, self.ctx, request.arm)
        return motion_from_plan(plan, kind, request.arm)
