"""``direct``: the paper's own comparison (Sec. III-B, Fig. 7): the same action-tree trajectory,
executed as one direct push to the gate, without the herding steps.

Whatever the task planner proposes (herd or push), this strategy pushes along the whole
selected candidate trajectory, so the group is driven at the gate from its outlying points
without first being gathered.
"""

from __future__ import annotations

from typing import ClassVar

from planner.errors import GateInsideGroup
from planner.pipeline import plan_motion
from planner.strategies.base import Motion, MotionRequest, Strategy
from planner.strategies.paths import motion_from_plan, sweep_to_gate


class DirectStrategy(Strategy):
    """Direct brute-force pushing along the action-tree trajectory."""

    name: ClassVar[str] = "direct"

    def plan(self, request: MotionRequest) -> Motion:
        try:
            plan = plan_motion(
                request.group, self.ctx.workspace, "push", self.ctx.tree, self.ctx.refiner
            )
        except GateInsideGroup:
            return sweep_to_gate(request.group, self.ctx, request.arm)
        return motion_from_plan(plan, "push", request.arm)
