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

A herd whose segment would end at the gate point (a group with one farthest point, whose
candidate is the straight run to the gate) is planned as a push (``herd_to_gate`` param,
default ``"push"``; ``"herd"`` keeps the old stroke): a herd stops its crossbar at the gate
plane and leaves its candies on the lip of the opening, where a candy can come to rest
beyond the table's edge and above the box, neither on the table nor delivered
(development seed 9, arms: the last of 137 candies so, ``particles_lost`` 1); the push
carries them through the opening.

Every herd segment and push path is shifted along its crossbar so the crossbar's ends keep
``edge_margin_m`` (param, default ``edges.EDGE_MARGIN_M``; 0 turns it off) inside the
table's free edges (``edges.keep_off_edges``), the push direction kept and the farthest
particle still under the bar; the stroke planner's touch-down retreat stops at the same
margin (``Motion.edge_margin_m``).

With ``herd_select="cohesion"`` (param; default ``"rule"``, the paper's candidate) a herd
follows the candidate whose segment the snowplough model of ``planner.cohesion_predict``
predicts to leave the most cohesive pile (``cohesive_pick``; ``herd_select_margin``, default
0, is the lead another candidate needs over the rule's). Not the default: on development
seeds 20..39 (arms) it moved the herding-phase cohesiveness by +0.001 (0.6946 -> 0.6955,
paired sd 0.021, 10 of 20 seeds better) for 3.7 more actions per episode.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import ClassVar

import numpy as np

from planner.action_tree import (
    build_action_tree,
    candidate_trajectories,
    select_farthest_points,
)
from planner.errors import GateInsideGroup, PlannerError
from planner.pipeline import plan_motion, select_candidate
from planner.strategies.base import Motion, MotionRequest, Strategy, StrategyContext
from planner.strategies.cohesive_pick import PathRule, pick_by_cohesion
from planner.strategies.edges import EDGE_MARGIN_M, keep_off_edges
from planner.strategies.paths import along_wall, make_motion, motion_from_plan, sweep_to_gate


class HerdStrategy(Strategy):
    """The paper's herding strategy."""

    name: ClassVar[str] = "herd"

    def plan(self, request: MotionRequest) -> Motion:
        motion = self._plan(request)
        margin = self._edge_margin()
        return replace(motion, edge_margin_m=margin) if margin > 0 else motion

    def _plan(self, request: MotionRequest) -> Motion:
        kind = request.kind
        ws, tree, refiner = self.ctx.workspace, self.ctx.tree, self.ctx.refiner
        if (
            kind == "herd"
            and self._choice("herd_to_gate", ("push", "herd")) == "push"
            and herd_ends_at_gate(request, self.ctx)
        ):
            kind = "push"  # a herd would stop at the gate's lip: carry through the opening
        sweep = along_wall(np.asarray(request.group.particles), ws)
        if sweep is not None:  # particles in a gate wall's shadow: slide them out along it
            return make_motion("push", request.arm, sweep[0], headings=sweep[1], touchdown=True)
        margin = self._edge_margin()
        path_rule = (lambda p: keep_off_edges(p, ws, margin)) if margin > 0 else None
        selected = request.trajectory_index
        try:
            if kind == "herd" and self._choice("herd_select", ("rule", "cohesion")) == "cohesion":
                selected = self._pick_by_cohesion(request, path_rule)
            # the tool down near the path's start: refine from its measured pose
            start = lambda path: request.run_on_start(np.asarray(path[0]))  # noqa: E731
            plan = plan_motion(
                request.group,
                ws,
                kind,
                tree,
                refiner,
                start=start,
                selected=selected,
                path_rule=path_rule,
            )
        except GateInsideGroup:
            return sweep_to_gate(request.group, self.ctx, request.arm)
        return motion_from_plan(plan, kind, request.arm)

    def _pick_by_cohesion(self, request: MotionRequest, path_rule: PathRule | None) -> int:
        """The candidate whose herd segment leaves the most cohesive pile (predicted over
        every particle of the scene; ``cohesive_pick``), the rule's kept within
        ``herd_select_margin`` (param, default 0).

        Raises:
            GateInsideGroup: the group encloses the gate (no tree).
        """
        ws, ts = self.ctx.workspace, self.ctx.tree
        points = select_farthest_points(request.group, ws.gate, ts, ws.tool_length_m)
        tree = build_action_tree(points, ws.gate)
        candidates = candidate_trajectories(tree)
        rule = request.trajectory_index
        if rule is None or not 0 <= rule < len(candidates):
            rule = select_candidate(tree, request.group, ws.gate, ts)
        if len(candidates) == 1:
            return rule
        particles = np.vstack([np.asarray(g.particles) for g in request.scene.groups])
        choice, _ = pick_by_cohesion(
            candidates,
            rule,
            particles,
            ws,
            margin=self._fraction("herd_select_margin", 0.0),
            path_rule=path_rule,
        )
        return choice

    def _choice(self, name: str, options: tuple[str, ...]) -> str:
        """A param that names one of ``options`` (the first is the default): ``herd_select``
        (``"rule"``, the paper's candidate, or ``"cohesion"``, ``cohesive_pick``) and
        ``herd_to_gate`` (``"push"`` or ``"herd"``).

        Raises:
            PlannerError: any other value.
        """
        v = self.ctx.params.get(name, options[0])
        if v not in options:
            raise PlannerError(f"{name} must be {' or '.join(map(repr, options))}, got {v!r}")
        return str(v)

    def _fraction(self, name: str, default: float) -> float:
        """A param in [0, 1].

        Raises:
            PlannerError: not a number in [0, 1].
        """
        v = self.ctx.params.get(name, default)
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v <= 1:
            raise PlannerError(f"{name} must be a number in [0, 1], got {v!r}")
        return float(v)

    def _edge_margin(self) -> float:
        """The ``edge_margin_m`` param (metres, >= 0; 0 = no keep-off).

        Raises:
            PlannerError: not a finite length >= 0.
        """
        v = self.ctx.params.get("edge_margin_m", EDGE_MARGIN_M)
        if (
            isinstance(v, bool)
            or not isinstance(v, int | float)
            or not (math.isfinite(v) and v >= 0)
        ):
            raise PlannerError(f"edge_margin_m must be a finite length >= 0 m, got {v!r}")
        return float(v)


def herd_ends_at_gate(request: MotionRequest, ctx: StrategyContext) -> bool:
    """Whether the herd segment of ``request``'s group ends at the gate point: the action
    tree chooses a single farthest point (the group's particles lie farther apart than the
    spacing, or it holds one), so every candidate is the straight run to the gate."""
    try:
        points = select_farthest_points(
            request.group, ctx.workspace.gate, ctx.tree, ctx.workspace.tool_length_m
        )
    except PlannerError:
        return False  # no tree (e.g. the gate inside the group): the plan decides
    return points.shape[0] == 1
