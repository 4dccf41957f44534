"""``plan_stroke``: a strategy's motion, the scene and the tool's measured state -> one
executable, timed :class:`~planner.stroke.value.Stroke` with every rule applied.

Order of the rules: the crossbar-end wall shift on an unrefined path (``motion.clear_walls``),
at its points and swept between them,
short steps dropped, a stroke that would not move nudged one tool width along its heading,
reach clipping, touch-down clearing (unless the stroke runs on from a tool already on the
table), the region check; then the times (the MPC's speeds when the slide is the MPC's own
trajectory, else the tool speed) and the approach / lower / stroke / lift parts.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.errors import InvalidInput
from planner.scene import Scene
from planner.stroke.rules import (
    DENSIFY_STEP_M,
    MIN_STEP_M,
    allowed_region,
    clear_touchdown,
    clip_to_reach,
    crossbar_clearance,
    densify,
    drop_short_steps,
    keep_crossbar_clear,
    keep_sweep_clear,
    path_headings,
)
from planner.stroke.timing import mpc_speeds, slide_times, unwrap, vertical_s
from planner.stroke.value import Stroke, StrokeSettings, ToolState
from planner.workspace import Workspace


def all_particles(scene: Scene | None) -> np.ndarray:
    """Every particle centre (n, 2) of a scene's groups, table frame."""
    groups = getattr(scene, "groups", ())
    if not groups:
        return np.zeros((0, 2))
    return np.vstack([np.asarray(g.particles, dtype=float) for g in groups])


def runs_on(kind: str, tool: ToolState | None, start: np.ndarray, s: StrokeSettings) -> bool:
    """Whether a stroke starting at ``start`` (2,) runs on from ``tool`` without a lift: a
    herding stroke, the tool down on the table and within ``run_on_m`` of the start."""
    if kind != "herd" or s.run_on_m <= 0 or tool is None or tool.pose is None:
        return False
    if not (tool.holding and tool.down(s)):
        return False
    return float(np.linalg.norm(np.asarray(tool.pose[:2], dtype=float) - start)) <= s.run_on_m


def rule_path(
    motion: Any,
    particles: np.ndarray,
    ws: Workspace,
    s: StrokeSettings,
    clearance_m: float,
    touchdown: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The motion's path and headings with the path rules applied (module doc), (m, 2)/(m,)."""
    path = np.asarray(motion.path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 1 or not np.all(np.isfinite(path)):
        raise InvalidInput(f"a stroke path must be finite (m, 2), got {path.shape}")
    if path.shape[0] == 1:
        path = np.vstack([path, path])
    headings = path_headings(path) if motion.headings is None else np.asarray(motion.headings)
    if motion.clear_walls:  # an unrefined path: densified, the crossbar kept off the walls
        path = densify(path, DENSIFY_STEP_M)
        headings = path_headings(path)
        path = keep_crossbar_clear(path, headings, ws.walls, ws.tool_length_m, clearance_m)
        path, headings = keep_sweep_clear(path, headings, ws.walls, ws.tool_length_m, clearance_m)
    path, headings = drop_short_steps(path, np.asarray(headings, dtype=float))
    if path.shape[0] < 2 or np.linalg.norm(path[-1] - path[0]) < MIN_STEP_M:
        h = headings[0]  # a motion that would not move: nudge one tool width along the heading
        path = np.vstack([path[0], path[0] + 0.02 * np.array([np.cos(h), np.sin(h)])])
        headings = np.array([h, h])
    path = clip_to_reach(path, ws)
    if touchdown and particles.shape[0]:
        margin = float(getattr(motion, "edge_margin_m", 0.0))
        path, headings = clear_touchdown(path, headings, particles, ws, s.back_off_m, margin)
    bad = ~allowed_region(densify(path, s.check_step_m), ws, s.gate_entry_m)
    if np.any(bad):
        raise InvalidInput("the stroke path leaves the region the tool may visit")
    return path, headings


def plan_stroke(
    motion: Any,
    scene: Scene | None,
    tool: ToolState | None,
    workspace: Workspace,
    settings: StrokeSettings | None = None,
    clearance_m: float = 0.007,
    mpc_dt_s: float | None = None,
) -> Stroke:
    """The executable stroke for ``motion`` (a ``planner.strategies.base.Motion``).

    Args:
        motion: kind, arm, path (m, 2), headings or None, the MPC result behind the path and
            whether the path is that result's own trajectory (``timed``).
        scene: the latest scene (its particles decide where the tool may touch down).
        tool: the arm's measured tool state (None: unknown, the stroke starts in the air).
        workspace: the cell geometry.
        settings: heights, speeds and the run-on distance.
        clearance_m: crossbar-end clearance from the walls on an unrefined path.
        mpc_dt_s: the MPC's time step; with ``motion.timed`` the slide follows its speeds.

    Raises:
        InvalidInput: a path that is not finite (m, 2) or leaves the allowed region.
    """
    s = settings or StrokeSettings()
    raw0 = np.asarray(motion.path, dtype=float)[0]
    run_on = runs_on(motion.kind, tool, raw0, s)
    particles = all_particles(scene)
    touchdown = bool(getattr(motion, "touchdown", True)) and not run_on
    path, headings = rule_path(motion, particles, workspace, s, clearance_m, touchdown)
    refined = motion.refined
    timed = bool(s.mpc_timing and motion.timed and refined is not None and mpc_dt_s)
    here = None
    if run_on:
        assert tool is not None and tool.pose is not None
        here = np.asarray(tool.pose, dtype=float)
    return assemble_stroke(
        motion.arm,
        motion.kind,
        path,
        headings,
        s,
        here=here,
        refined=refined,
        mpc_dt_s=mpc_dt_s if timed else None,
        candidates=tuple(np.asarray(c) for c in motion.candidates),
        selected=motion.selected,
        workspace=workspace,
        clearance_m=clearance_m,
    )


TOUCHDOWN_SHIFT_M = 0.05
"""Farthest sideways (along the crossbar) a touch-down point may move to clear a wall."""


def touchdown_point(
    start: np.ndarray,
    heading: float,
    s: StrokeSettings,
    ws: Workspace | None,
    clearance_m: float = 0.007,
) -> np.ndarray:
    """Where the tool is lowered (table frame, metres): ``back_off_m`` behind ``start``
    against ``heading``, or closer (1 mm steps) where that point would leave the region the
    tool may visit, or where the crossbar lowered there would come within ``clearance_m`` of a
    gate wall's centre line (lowered onto a wall's top, the tool sticks there and the stroke
    runs blocked); failing that, shifted sideways along the crossbar (5 mm steps, up to
    ``TOUCHDOWN_SHIFT_M``), and failing that the allowed point with the most clearance.

    The crossbar must also stay clear while it slides from the touch-down point to
    ``start`` (its clearance along that slide at least the smaller of ``clearance_m`` and its
    clearance at ``start``): a point shifted sideways past a wall's end would otherwise drag
    the crossbar through the wall, and a candy caught there is flung off the table
    (development seed 49, arms: a touch-down 4.5 cm sideways, beyond the gate, threw the last
    candy 0.5 m).
    """
    start = np.asarray(start, dtype=float)
    back = -np.array([np.cos(heading), np.sin(heading)])
    side = np.array([-np.sin(heading), np.cos(heading)])
    backs = [max(float(b), 0.0) for b in np.arange(s.back_off_m, -1e-9, -0.001)]
    steps = np.arange(0.0, TOUCHDOWN_SHIFT_M + 1e-9, 0.005)
    shifts = [0.0] + [float(v) for d in steps[1:] for v in (d, -d)]
    if ws is None:
        return start + backs[0] * back
    at_start = crossbar_clearance(start, heading, ws.walls, ws.tool_length_m)
    need_slide = min(clearance_m, at_start)
    best, best_gap = start, -np.inf
    for shift in shifts:
        for b in backs:
            p = start + b * back + shift * side
            if not allowed_region(p[None], ws, s.gate_entry_m)[0]:
                continue
            gap = crossbar_clearance(p, heading, ws.walls, ws.tool_length_m)
            if gap <= best_gap and gap < clearance_m:
                continue  # neither acceptable nor better than the best so far
            slide = slide_clearance(p, start, heading, ws)
            if gap >= clearance_m and slide >= need_slide:
                return p
            if min(gap, slide) > best_gap:
                best, best_gap = p, min(gap, slide)
    return best


SLIDE_STEP_M = 0.002
"""Spacing of the crossbar poses at which ``slide_clearance`` measures a slide."""


def slide_clearance(p: np.ndarray, start: np.ndarray, heading: float, ws: Workspace) -> float:
    """Smallest clearance (m) from the gate walls of the crossbar (at ``heading``) sliding in
    a straight line from ``p`` to ``start`` (table frame, metres), ``start`` excluded; inf
    when the two are the same point."""
    length = float(np.linalg.norm(start - p))
    k = int(np.ceil(length / SLIDE_STEP_M))
    if k == 0:
        return np.inf
    return min(
        crossbar_clearance(p + (start - p) * (i / k), heading, ws.walls, ws.tool_length_m)
        for i in range(k)
    )


def assemble_stroke(
    arm: str,
    kind: str,
    path: np.ndarray,
    headings: np.ndarray,
    settings: StrokeSettings,
    *,
    here: np.ndarray | None = None,
    refined: Any = None,
    mpc_dt_s: float | None = None,
    candidates: tuple[np.ndarray, ...] = (),
    selected: int | None = None,
    workspace: Workspace | None = None,
    clearance_m: float = 0.007,
) -> Stroke:
    """Times and parts for a ruled path (m, 2) with headings (m,).

    From the air (``here`` None): approach at hover height ``back_off_m`` behind ``path[0]``
    against the first heading (closer where that leaves ``workspace``'s region), lower,
    slide to ``path[0]`` and along the path. Run on (``here`` the tool's (4,) pose on the
    table): slide from there. The slide runs at the
    MPC's speeds when ``mpc_dt_s`` is given (``refined.states`` timed every ``mpc_dt_s``),
    else at the tool speed; a push (and every stroke with ``run_on_m`` 0) ends with a lift.
    """
    s = settings
    z_w, z_h = s.work_z_m, s.hover_z_m
    if here is not None:
        xy = np.vstack([here[:2], path])
        yaw = unwrap(np.concatenate([[here[3]], headings]))
        lead_t: list[float] = []
        lead_parts: list[str] = []
    else:
        h0 = float(headings[0])
        back = touchdown_point(path[0], h0, s, workspace, clearance_m)
        xy = np.vstack([back, path])
        yaw = unwrap(np.concatenate([[h0], headings]))
        lead_t, lead_parts = [0.0, vertical_s(s)], ["approach", "lower"]
    speeds = None
    if mpc_dt_s is not None and refined is not None:
        speeds = mpc_speeds(xy, np.asarray(refined.states), float(mpc_dt_s))
    t_slide = slide_times(xy, yaw, s, speeds)
    poses = []
    if lead_t:
        poses.append(np.array([[xy[0, 0], xy[0, 1], z_h, yaw[0]]]))
    poses.append(np.column_stack([xy, np.full(xy.shape[0], z_w), yaw]))
    t0 = lead_t[-1] if lead_t else 0.0
    times = lead_t[:1] + list(t0 + t_slide)
    parts = lead_parts + ["stroke"] * (xy.shape[0] - (1 if lead_t else 0))
    ends_down = kind == "herd" and s.run_on_m > 0
    if not ends_down:
        poses.append(np.array([[xy[-1, 0], xy[-1, 1], z_h, yaw[-1]]]))
        times.append(times[-1] + vertical_s(s))
        parts.append("lift")
    return Stroke(
        arm=arm,
        kind=kind,
        poses=np.vstack(poses),
        times=np.array(times),
        parts=tuple(parts),
        path=path,
        headings=headings,
        mpc_status=None if refined is None else refined.status,
        mpc_solve_s=None if refined is None else float(refined.solve_time_s),
        lifted=here is None,
        ends_down=ends_down,
        timed_by_mpc=speeds is not None,
        candidates=candidates,
        selected=selected,
    )
