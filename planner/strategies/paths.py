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
from planner.workspace import Workspace

__all__ = [
    "all_particles",
    "along_wall",
    "make_motion",
    "motion_from_plan",
    "path_headings",
    "sweep_to_gate",
]

HUG_M = 0.012
"""A particle whose centre is within this distance of a gate wall's face (beside the wall,
on the table side, not in front of the opening) hugs the wall: a crossbar square to the
push direction cannot reach it without touching the wall."""
ALONG_OFFSET_M = 0.0125
"""The along-wall sweep runs the crossbar's line this far from the wall's face (17.5 mm from
the wall's centre line, clear of the walls' 7 mm margin)."""
BEYOND_END_M = 0.025
"""How far past a wall's end, into the opening, the along-wall sweep carries the particles."""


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


def along_wall(points: np.ndarray, ws: Workspace) -> tuple[np.ndarray, np.ndarray] | None:
    """The sweep for particles (n, 2) that all hug the same gate wall (``HUG_M``), or None.

    Such particles lie in the wall's shadow: a push square to them needs the crossbar's end
    at the wall, which the wall clearance forbids, so the pushes repeat without moving them
    (development seed 0, arms: one candy 2.6 cm from the right wall's end, pushed 25 times
    to the end of the budget). The sweep instead turns the crossbar parallel to the wall
    (heading +x) and slides it along the wall toward the opening, from 4 cm beyond the
    particle farthest from the opening to ``BEYOND_END_M`` past the wall's end: the
    crossbar's leading end carries the particles out of the shadow to the opening, where a
    push delivers them. Returns (path (2, 2), headings (2,)), table frame.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[0] == 0 or pts.shape[1] != 2:
        return None
    face = ws.gate_x - ws.wall_thickness_m / 2
    half = ws.gate_opening_m / 2
    beside = np.abs(pts[:, 1]) > half
    hugging = beside & (pts[:, 0] >= face - HUG_M) & (pts[:, 0] <= face)
    side = np.sign(pts[:, 1])
    if not np.all(hugging) or not np.all(side == side[0]):
        return None
    s = float(side[0])
    far = float(np.max(np.abs(pts[:, 1])))
    edge = ws.table_y[1] if s > 0 else -ws.table_y[0]
    start = min(far + 0.04, edge - 0.005)
    x = face - ALONG_OFFSET_M
    path = np.array([[x, s * start], [x, s * (half - BEYOND_END_M)]])
    return path, np.zeros(2)
