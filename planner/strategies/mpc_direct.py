"""``mpc-direct``: the "MPC" column of the paper's Table I, after Gold et al. 2022.

Source: Gold, Nguyen, Liu, Hauser, Toussaint et al., "Model predictive interaction control
for aggregating particles" (2022), the paper's reference [gold2022model]. The paper describes
it as focusing "on efficiently aggregating the particles rather than maintaining an optimal
shape" (Sec. III-B). What is kept here: a model-predictive controller (this project's MPC,
``ctx.refiner.refine(..., reference="path")``, tracked in receding-horizon chunks) drives the
tool along a straight push toward the gate, in repeated passes, with no action tree and no
herding steps. Each pass starts behind the group's far side, seen from the gate; when the
group is spread (its farthest-from-gate particle lies more than ``spread_factor`` compact-pile
radii from the centroid) the pass starts behind that particle instead, so stragglers are swept
in first (an anchor a pass did not move is left out afterwards: :class:`StallGuard`).

Added for the twin's T-tool: when the group sits beside the opening against a gate wall,
no straight push reaches it without the crossbar entering the wall, so the pass becomes a
plough sweep along the wall into the opening (:func:`wall_sweep`; not MPC-refined, since its
heading is not the direction of travel).

Simplified: Gold et al. optimise the tool motion against a learned/physical particle model;
here the MPC only tracks a geometric reference (the particle dynamics are not in the
controller), which is what "the same MPC" in the issue asks for.

Parameters (``params``): ``spread_factor`` (1.5), ``behind_m`` (0.02) gap between the anchor
particle's edge and the touch-down point, ``pre_gate_m`` (0.05) the push is aligned with the
gate this far before it, ``through_m`` (0.02) how far beyond the gate plane it ends,
``mpc_chunks`` (4) receding-horizon calls per pass, ``approach_m`` (see ``paths``).

The helpers here (:func:`push_start`, :func:`straight_push`, :func:`track_with_mpc`,
:func:`wall_sweep`, :func:`direct_pass`, :class:`StallGuard`) are shared by the other
baselines.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from planner.errors import NoParticlesFound, PlannerError
from planner.mpc import RefinedTrajectory
from planner.scene import Scene
from planner.strategies.base import Motion, MotionRequest, Strategy, StrategyContext
from planner.strategies.paths import make_motion
from planner.stroke.rules import allowed_region
from planner.stroke.value import StrokeSettings
from planner.workspace import Workspace

PACKING = 0.8  # area fraction of a compact pile of discs (random close packing ~0.82)
TABLE_MARGIN_M = 0.01  # tool start points stay this far inside the table edges
REACHED_M = 0.005  # an MPC chunk whose last state is this close to the path end finishes it
WALL_ZONE_M = 0.07  # beside the opening and this close to the gate plane: sweep along the wall


def compact_radius(n: int, radius_m: float) -> float:
    """Radius (m) of a compact round pile of ``n`` discs of radius ``radius_m``."""
    return radius_m * math.sqrt(max(n, 1) / PACKING)


def unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """``v / |v|``, or ``fallback`` when ``v`` is (nearly) zero."""
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.asarray(fallback, dtype=float)


def scene_points(scene: Scene) -> np.ndarray:
    """Every particle centre of the scene (n, 2), all groups together.

    Raises:
        NoParticlesFound: the scene holds no particle.
    """
    groups = [g.particles for g in scene.groups if g.particle_count]
    if not groups:
        raise NoParticlesFound("the scene has no particle to work on")
    return np.vstack(groups)


def gate_points(ws: Workspace, pre_gate_m: float = 0.05, through_m: float = 0.02) -> np.ndarray:
    """(2, 2): the aligned approach point before the gate and the end point beyond it."""
    g = ws.gate
    return np.array([[g[0] - pre_gate_m, g[1]], [g[0] + through_m, g[1]]])


def clamp_to_table(p: np.ndarray, ws: Workspace, margin_m: float = TABLE_MARGIN_M) -> np.ndarray:
    """``p`` (2,) moved inside the table top shrunk by ``margin_m``."""
    lo = np.array([ws.table_x[0], ws.table_y[0]]) + margin_m
    hi = np.array([ws.table_x[1], ws.table_y[1]]) - margin_m
    return np.clip(p, lo, hi)


def clear_of_walls(
    start: np.ndarray, toward: np.ndarray, ws: Workspace, clearance_m: float = 0.015
) -> np.ndarray:
    """``start`` (2,) moved back in -x until the T-tool's crossbar, heading toward ``toward``,
    keeps ``clearance_m`` from the gate plane outside the opening (the tool cannot land in a
    wall), then kept on the table."""
    p = np.asarray(start, dtype=float).copy()
    half = ws.tool_length_m / 2
    opening = ws.gate_opening_m / 2 - clearance_m
    for _ in range(20):  # the heading turns as p moves back: iterate to a fixed point
        d = unit(np.asarray(toward, dtype=float) - p, np.array([1.0, 0.0]))
        bar = half * np.array([-d[1], d[0]])
        ends = np.array([p + bar, p - bar, p])
        if np.all(np.abs(ends[:, 1]) <= opening):
            break  # in front of the opening: the gate corridor is free
        excess = float(ends[:, 0].max()) - (ws.gate_x - clearance_m)
        if excess <= 1e-7:
            break
        p[0] -= excess + 1e-6
    return clamp_to_table(p, ws)


def straight_push(start: np.ndarray, ws: Workspace, pre_gate_m: float, through_m: float):
    """A straight push from ``start`` toward the gate, aligned with it and through it (m, 2).

    The path runs start -> the point ``pre_gate_m`` before the gate -> ``through_m`` beyond
    it; a start already in the gate corridor goes straight to the end point.
    """
    pre, end = gate_points(ws, pre_gate_m, through_m)
    start = np.asarray(start, dtype=float)
    if start[0] > pre[0] - 0.005:
        return np.vstack([start, end])
    return np.vstack([start, pre, end])


def behind(point: np.ndarray, aim: np.ndarray, distance_m: float) -> np.ndarray:
    """The point ``distance_m`` behind ``point`` on the line from ``aim`` through it."""
    return point + distance_m * unit(point - aim, np.array([-1.0, 0.0]))


def push_start(
    points: np.ndarray,
    ws: Workspace,
    radius_m: float,
    spread_factor: float = 1.5,
    behind_m: float = 0.02,
    pre_gate_m: float = 0.05,
) -> tuple[np.ndarray, str]:
    """Where a direct pass starts and why (``"spread"`` or ``"compact"``).

    Spread (the particle farthest from the gate lies more than ``spread_factor`` compact
    radii from the centroid): just behind that particle, on the line from the aligned gate
    approach point through it. Compact: behind the group's far edge on the line from that
    point through the centroid.
    """
    aim = gate_points(ws, pre_gate_m)[0]
    c = points.mean(axis=0)
    d_aim = np.linalg.norm(points - aim, axis=1)
    far = points[int(np.argmax(d_aim))]
    gap = radius_m + behind_m
    if np.linalg.norm(far - c) > spread_factor * compact_radius(points.shape[0], radius_m):
        return clear_of_walls(behind(far, aim, gap), aim, ws), "spread"
    u = unit(c - aim, np.array([-1.0, 0.0]))
    extent = float(np.max((points - c) @ u))
    return clear_of_walls(c + (extent + gap) * u, aim, ws), "compact"


def wall_side(points: np.ndarray, ws: Workspace, zone_m: float = WALL_ZONE_M) -> int:
    """+1 / -1 when the centroid of ``points`` (n, 2) lies beside the opening (within
    ``zone_m`` of the gate plane, |y| beyond the opening's inner part) on the +y / -y side,
    else 0: there a straight push cannot reach the particles without the crossbar hitting the
    wall."""
    c = points.mean(axis=0)
    inner = ws.gate_opening_m / 2 - ws.tool_length_m * 0.35
    if c[0] > ws.gate_x - zone_m and abs(c[1]) > inner:
        return 1 if c[1] > 0 else -1
    return 0


def in_wall_zone(point: np.ndarray, ws: Workspace) -> bool:
    """Whether one point (2,) lies beside the opening against a gate wall (see wall_side)."""
    return wall_side(np.asarray(point, dtype=float).reshape(1, 2), ws) != 0


def wall_sweep(
    points: np.ndarray,
    side: int,
    ws: Workspace,
    radius_m: float,
    plough_deg: float = 45.0,
    clearance_m: float = 0.01,
    through_m: float = 0.02,
) -> tuple[np.ndarray, np.ndarray]:
    """A plough sweep along the gate wall on ``side`` toward the opening, then through it.

    The tooltip runs parallel to the wall, as close as a crossbar turned ``plough_deg`` toward
    the wall allows (its end keeps ``clearance_m`` from the wall's centre line), from beyond
    the group's outermost particle to the opening's centre line, turns to face the gate and
    pushes through. Returns (path (4, 2), headings (4,)) - the heading is not the direction
    of travel, so this path is not an MPC (unicycle) reference.
    """
    beta = math.radians(plough_deg)
    half = ws.tool_length_m / 2
    x_tip = ws.gate_x - clearance_m - half * math.cos(beta)
    h = side * (beta - math.pi / 2)
    near = points[(points[:, 0] > x_tip - half) & (side * points[:, 1] > 0)]
    y_far = float(np.max(side * near[:, 1])) if near.size else ws.gate_opening_m / 2
    y0 = side * (y_far + radius_m + half * math.sin(beta) + clearance_m)
    y0 = float(np.clip(y0, ws.table_y[0] + TABLE_MARGIN_M, ws.table_y[1] - TABLE_MARGIN_M))
    path = np.array([[x_tip, y0], [x_tip, 0.0], [x_tip + 0.01, 0.0], [ws.gate_x + through_m, 0.0]])
    return path, np.array([h, h, 0.0, 0.0])


def direct_pass(
    ctx: StrategyContext, arm: str, points: np.ndarray, radius_m: float, kind: str = "push"
) -> Motion:
    """One direct pass at the gate for ``points`` (n, 2): a wall sweep when they sit beside the
    opening, else the MPC-tracked straight push from :func:`push_start`."""
    ws = ctx.workspace
    through = param(ctx, "through_m", 0.02)
    side = wall_side(points, ws)
    if side:
        path, headings = wall_sweep(points, side, ws, radius_m, through_m=through)
        return make_motion(kind, arm, path, ctx, headings=headings, candidates=(path,),
                           selected=0)  # fmt: skip
    pre_m = param(ctx, "pre_gate_m", 0.05)
    start, _ = push_start(points, ws, radius_m, param(ctx, "spread_factor", 1.5),
                          param(ctx, "behind_m", 0.02), pre_m)  # fmt: skip
    path = straight_push(start, ws, pre_m, through)
    return tracked_motion(kind, arm, path, ctx, int(param(ctx, "mpc_chunks", 4)))


class StallGuard:
    """Remembers targets a stroke did not move, so a rule stops choosing them.

    A rule's target (the particle to collect, the anchor of a pass) that is chosen again
    within ``tol_m`` of where it was at the previous motion did not move: it is marked stuck
    (e.g. under the table edge) and points within ``2 tol_m`` of a stuck position are left out
    of the next decisions, until they move.
    """

    def __init__(self, tol_m: float = 0.005) -> None:
        self.tol_m = tol_m
        self.last: np.ndarray | None = None
        self.stuck: list[np.ndarray] = []

    def usable(self, points: np.ndarray) -> np.ndarray:
        """``points`` without the stuck ones (all of them when every point is stuck)."""
        if not self.stuck:
            return points
        d = np.min(np.linalg.norm(points[:, None] - np.array(self.stuck)[None], axis=2), axis=1)
        keep = d > 2 * self.tol_m
        return points[keep] if keep.any() else points

    def stalled(self, target: np.ndarray) -> bool:
        """Record ``target`` (2,); True (and marked stuck) when it did not move since last."""
        target = np.asarray(target, dtype=float)
        hit = self.last is not None and bool(np.linalg.norm(target - self.last) < self.tol_m)
        self.last = target.copy()
        if hit:
            self.stuck.append(target.copy())
        return hit


def _combine(parts: list[RefinedTrajectory], status: str, fallback: bool) -> RefinedTrajectory:
    states = np.vstack([parts[0].states[:1]] + [p.states[1:] for p in parts])
    return RefinedTrajectory(
        states=states,
        controls=np.vstack([p.controls for p in parts]),
        status=status,
        min_clearance=min(p.min_clearance for p in parts),
        solve_time_s=sum(p.solve_time_s for p in parts),
        fallback=fallback,
        solver=parts[-1].solver,
        iterations=sum(p.iterations for p in parts),
    )


def track_with_mpc(
    ctx: StrategyContext, path: np.ndarray, chunks: int = 4
) -> tuple[np.ndarray, np.ndarray | None, RefinedTrajectory | None]:
    """The MPC tracking ``path`` (m, 2) with a time-indexed reference, chunk after chunk.

    Each call covers one horizon (about 0.4 m at the nominal speed); the next starts from its
    last state (the refiner warm-starts from the shifted solution). Returns (tooltip path,
    headings, combined result). When a call is not ``optimal``, the path does not reach the
    end within ``chunks`` calls, or the result leaves the region the tool may visit, the raw
    path is returned (headings None) with the result marked ``fallback`` and its status.
    """
    ws = ctx.workspace
    first = path[1] - path[0]
    start = np.array([path[0, 0], path[0, 1], math.atan2(first[1], first[0])])
    parts: list[RefinedTrajectory] = []
    u_prev = np.zeros(2)
    reached = False
    for _ in range(max(1, chunks)):
        try:
            out = ctx.refiner.refine(path, start, ws.walls, reference="path", u_prev=u_prev)
        except PlannerError:
            break
        parts.append(out)
        if out.status != "optimal" or out.fallback:
            return path, None, _combine(parts, out.status, True)
        if np.linalg.norm(out.states[-1, :2] - path[-1]) < REACHED_M:
            reached = True
            break
        start, u_prev = out.states[-1].copy(), out.controls[-1].copy()
    if not parts:
        return path, None, None
    xy = parts[0].states[:1, :2]
    xy = np.vstack([xy] + [p.states[1:, :2] for p in parts])
    inside = bool(np.all(allowed_region(xy, ws, StrokeSettings().gate_entry_m)))
    if not (reached and inside):
        return path, None, _combine(parts, "infeasible", True)
    combined = _combine(parts, "optimal", False)
    return combined.states[:, :2], combined.states[:, 2], combined


def tracked_motion(
    kind: str, arm: str, path: np.ndarray, ctx: StrategyContext, chunks: int = 4
) -> Motion:
    """A ``Motion`` along ``path``, refined by the MPC when it can be trusted."""
    xy, headings, refined = track_with_mpc(ctx, path, chunks)
    return make_motion(kind, arm, xy, ctx, headings=headings, candidates=(path,), selected=0,
                       refined=refined, timed=headings is not None)  # fmt: skip


def param(ctx: StrategyContext, name: str, default: float) -> Any:
    """A strategy parameter from ``ctx.params`` (a finite number), else ``default``.

    Raises:
        PlannerError: the parameter is not a finite number.
    """
    v = ctx.params.get(name, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise PlannerError(f"strategy parameter {name} must be a finite number, got {v!r}")
    return v


class MpcDirectStrategy(Strategy):
    """Repeated MPC-tracked straight passes toward the gate (no action tree)."""

    name: ClassVar[str] = "mpc-direct"

    def __init__(self, ctx: StrategyContext) -> None:
        super().__init__(ctx)
        self.guard = StallGuard()

    def plan(self, request: MotionRequest) -> Motion:
        ctx = self.ctx
        pts = np.asarray(request.group.particles, dtype=float)
        if pts.shape[0] == 0:
            raise NoParticlesFound("the target group has no particle")
        radius = float(request.scene.particle_radius)
        pts = self.guard.usable(pts)
        aim = gate_points(ctx.workspace, param(ctx, "pre_gate_m", 0.05))[0]
        far = pts[int(np.argmax(np.linalg.norm(pts - aim, axis=1)))]
        spread = param(ctx, "spread_factor", 1.5) * compact_radius(pts.shape[0], radius)
        if np.linalg.norm(far - pts.mean(axis=0)) > spread and self.guard.stalled(far):
            pts = self.guard.usable(pts)  # the pass did not move its anchor: leave it out
        return direct_pass(ctx, request.arm, pts, radius)
