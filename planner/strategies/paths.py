"""Building a strategy's :class:`~planner.strategies.base.Motion` from planned tool paths.

The geometry and safety rules (reach, touch-down, crossbar-end clearance) are the stroke
planner's (``planner.stroke``); a motion only says which path, which MPC result, and whether
that path still needs its crossbar kept off the walls (an unrefined path).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.scene import Group
from planner.strategies.base import Motion, StrategyContext
from planner.stroke.plan import all_particles
from planner.stroke.rules import path_headings, sweep_path

__all__ = ["all_particles", "make_motion", "motion_from_plan", "path_headings", "sweep_to_gate"]


def make_motion(
    kind: str,
    arm: str,
    path: np.ndarray,
    ctx: StrategyContext | None = None,
    *,
    headings: np.ndarray | None = None,
    candidates: tuple[np.ndarray, ...] = (),
    selected: int | None = None,
    refined: Any = None,
    clear_walls: bool = False,
    timed: bool = False,
    touchdown: bool = False,
) -> Motion:
    """A ``Motion`` for a tooltip path (m, 2), table frame; ``ctx`` is accepted for the
    strategies' call sites and not used."""
    return Motion(
        kind,  # type: ignore[arg-type]
        arm,  # type: ignore[arg-type]
        np.asarray(path, dtype=float),
        None if headings is None else np.asarray(headings, dtype=float),
        refined,
        tuple(np.asarray(c) for c in candidates),
        selected,
        clear_walls,
        timed,
        touchdown,
    )


def sweep_to_gate(group: Group, ctx: StrategyContext, arm: str, start: object = None) -> Motion:
    """A push for a group the action tree refuses (its contour encloses the gate, e.g. a pile
    spread along both gate walls): sweep from behind its particle farthest from the gate,
    straight at the gate, square through the opening; refined by the MPC (from ``start``
    [x, y, theta] when given, else from the path's start heading along it)."""
    ws = ctx.workspace
    path = sweep_path(np.asarray(group.particles, dtype=float), ws)
    d = path[1] - path[0]
    pose = np.array([path[0, 0], path[0, 1], float(np.arctan2(d[1], d[0]))])
    refined = ctx.refiner.refine(path, pose if start is None else start, ws.walls,
                                 reference="path")  # fmt: skip
    return _from_refined(path, refined, (path,), 0, "push", arm)


def motion_from_plan(plan: Any, kind: str, arm: str, ctx: StrategyContext | None = None) -> Motion:
    """A ``Motion`` from a ``planner.pipeline.MotionPlan``: the MPC path when it is trusted
    (status ``optimal``), else the unrefined path the plan marks as its fallback."""
    return _from_refined(
        np.asarray(plan.path, dtype=float), plan.refined, plan.candidates, plan.selected, kind, arm
    )


def _from_refined(
    path: np.ndarray, refined: Any, candidates: Any, selected: int | None, kind: str, arm: str
) -> Motion:
    if refined is not None and refined.status == "optimal" and not refined.fallback:
        states = np.asarray(refined.states)
        return make_motion(kind, arm, states[:, :2], headings=states[:, 2],
                           candidates=tuple(candidates), selected=selected, refined=refined,
                           timed=True, touchdown=True)  # fmt: skip
    return make_motion(kind, arm, path, candidates=tuple(candidates), selected=selected,
                       refined=refined, clear_walls=True, touchdown=True)  # fmt: skip
