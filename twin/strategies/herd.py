"""``herd``: the paper's method (Sec. II-A/B): action-tree candidates, herd segment by segment,
push when the group is close and compact, every motion refined by the MPC.

The task planner decides between herd and push; this strategy follows it. A herd moves the
tooltip between two consecutive waypoints of the chosen candidate ("the tool moves between
two waypoints at a time"); a push follows the whole candidate to the gate and through it.
"""

from __future__ import annotations

from typing import ClassVar

from planner.pipeline import plan_motion
from twin.strategies.base import Motion, MotionRequest, Strategy
from twin.strategies.paths import all_particles, motion_from_plan


class HerdStrategy(Strategy):
    """The paper's herding strategy."""

    name: ClassVar[str] = "herd"

    def plan(self, request: MotionRequest) -> Motion:
        kind = request.kind
        plan = plan_motion(
            request.group,
            self.ctx.workspace,
            kind,
            self.ctx.tree,
            self.ctx.refiner,
        )
        return motion_from_plan(plan, kind, request.arm, self.ctx, all_particles(request.scene))
