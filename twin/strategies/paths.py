"""Turning planned tool paths into executable ``Herd``/``Push`` values (table frame, metres)."""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.tasks.actions import Herd, Push
from planner.workspace import Workspace
from twin.strategies.base import Motion, StrategyContext

MIN_STEP_M = 1e-3
EDGE_M = 0.005  # keep the tooltip this far inside the table's edges
BEYOND_GATE_M = 0.025  # how far past the gate plane a push may go (twin allows 0.03)


def path_headings(path: np.ndarray) -> np.ndarray:
    """Direction of travel (radians) at each point of a polyline (m, 2); the last repeats."""
    d = np.diff(path, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.append(h, h[-1])


def drop_short_steps(path: np.ndarray, headings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove points closer than 1 mm to the previous kept point (the MPC's tail dwells)."""
    keep = [0]
    for i in range(1, path.shape[0]):
        if np.linalg.norm(path[i] - path[keep[-1]]) >= MIN_STEP_M:
            keep.append(i)
    if len(keep) < 2:
        keep = [0, path.shape[0] - 1]
    return path[keep], headings[keep]


def with_approach(
    path: np.ndarray, headings: np.ndarray, approach_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Prepend a touch-down point ``approach_m`` behind the first point, along its heading."""
    if approach_m <= 0:
        return path, headings
    h = headings[0]
    back = path[0] - approach_m * np.array([np.cos(h), np.sin(h)])
    return np.vstack([back, path]), np.concatenate([[h], headings])


def clip_to_reach(path: np.ndarray, ws: Workspace) -> np.ndarray:
    """Clip a tooltip path to the table and, beyond the gate plane, to the opening (at most
    ``BEYOND_GATE_M`` past it), the region the twin and the robot accept."""
    out = path.copy()
    out[:, 0] = np.clip(out[:, 0], ws.table_x[0] + EDGE_M, ws.gate_x + BEYOND_GATE_M)
    out[:, 1] = np.clip(out[:, 1], ws.table_y[0] + EDGE_M, ws.table_y[1] - EDGE_M)
    beyond = out[:, 0] > ws.gate_x
    half = ws.gate_opening_m / 2 - EDGE_M
    out[beyond, 1] = np.clip(out[beyond, 1], -half, half)
    return out


def make_motion(
    kind: str,
    arm: str,
    path: np.ndarray,
    ctx: StrategyContext,
    *,
    headings: np.ndarray | None = None,
    candidates: tuple[np.ndarray, ...] = (),
    selected: int | None = None,
    refined: Any = None,
) -> Motion:
    """A ``Motion`` for a tooltip path, with headings and the touch-down approach added."""
    path = np.asarray(path, dtype=float)
    headings = path_headings(path) if headings is None else np.asarray(headings, dtype=float)
    path, headings = drop_short_steps(path, headings)
    if path.shape[0] < 2 or np.linalg.norm(path[-1] - path[0]) < MIN_STEP_M:
        # A motion that would not move: nudge one tool width along the heading.
        h = headings[0]
        path = np.vstack([path[0], path[0] + 0.02 * np.array([np.cos(h), np.sin(h)])])
        headings = np.array([h, h])
    approach = float(ctx.params.get("approach_m", 0.012))
    path, headings = with_approach(path, headings, approach)
    path = clip_to_reach(path, ctx.workspace)
    cls = Herd if kind == "herd" else Push
    action = cls(arm, path, headings, selected or 0)
    return Motion(action, candidates, selected, refined)


def motion_from_plan(plan: Any, kind: str, arm: str, ctx: StrategyContext) -> Motion:
    """A ``Motion`` from a ``planner.pipeline.MotionPlan``: the MPC path when it is trusted
    (status ``optimal``), else the unrefined path the plan marks as its fallback."""
    refined = plan.refined
    if refined is not None and refined.status == "optimal" and not refined.fallback:
        path, headings = refined.states[:, :2], refined.states[:, 2]
    else:
        path, headings = np.asarray(plan.path, dtype=float), None
    return make_motion(
        kind,
        arm,
        path,
        ctx,
        headings=headings,
        candidates=tuple(np.asarray(c) for c in plan.candidates),
        selected=plan.selected,
        refined=refined,
    )
