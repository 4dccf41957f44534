"""``herd``: the paper's method (Sec. II-A/B): action-tree candidates, herd segment by segment,
push when the group is close and compact, every motion refined by the MPC.

The task planner decides between herd and push; this strategy follows it. A herd moves the
tooltip between two consecutive waypoints of the chosen candidate ("the tool moves between
two waypoints at a time"); a herd that starts near the tool, which is down on the table,
is refined from the tool's measured pose (the stroke then runs on without a lift); a push
follows the whole candidate to the gate and through it.
A group whose outline encloses the gate (spread along both gate walls) has no tree; it is
swept straight at the gate from behind its outermost particle (``paths.sweep_to_gate``).
A group whose particles all hug one gate wall (in its shadow, where a square push cannot
reach them) is swept along the wall to the opening (``paths.along_wall``).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from planner.errors import GateInsideGroup
from planner.pipeline import plan_motion
from planner.strategies.base import Motion, MotionRequest, Strategy
from planner.strategies.paths import along_wall, make_motion, motion_from_plan, sweep_to_gate


class HerdStrategy(Strategy):
    """The paper's herding strategy."""

    name: ClassVar[str] = "herd"

    def plan(self, request: MotionRequest) -> Motion:
        kind = request.kind
        ws, tree, refiner = self.ctx.workspace, self.ctx.tree, self.ctx.refiner
        sweep = along_wall(np.asarray(request.group.particles), ws)
        if sweep is not None:  # particles in a gate wall's shadow: slide them out along it
            return make_motion("push", request.arm, sweep[0], headings=sweep[1], touchdown=True)
        try:
            # the tool down near the path's start: refine from its measured pose
            start = lambda path: request.run_on_start(np.asarray(path[0]))  # noqa: E731
            plan = plan_motion(
                request.group,
                ws,
                kind,
                tree,
                refiner,
                start=start,
                selected=request.trajectory_index,
            )
        except GateInsideGroup:
            return sweep_to_gate(request.group, self.ctx, request.arm)
        return motion_from_plan(plan, kind, request.arm)
