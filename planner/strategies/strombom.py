"""``strombom``: collect/drive shepherding after Strömbom et al. 2014, as a tool waypoint rule.

Source: Strömbom, Mann, Wilson, Hailes, Morton, Sumpter and King, "Solving the shepherding
problem: heuristics for herding autonomous, interacting agents", J. R. Soc. Interface 11
(2014) 20140719. Their shepherd, at each step: if some agent is farther than
f_N = r_a N^(2/3) from the flock's global centre of mass, *collect* it (move to a point
behind it, seen from the centre, so it is pushed toward the centre); otherwise *drive* (move
to the point r_a sqrt(N) behind the centre, seen from the target, so the flock is pushed
toward the target).

Simplified: the candies are passive (no flocking, no repulsion from the shepherd), so only
the shepherd's rule is kept and each decision becomes one tool stroke instead of one small
step: a collect stroke lands behind the outlier and pushes it to the edge of a compact pile
around the centre (``herd``); a drive stroke lands at the drive point - moved back to just
outside the group when the group reaches past it, since the tool cannot land on candies -
and pushes ``drive_stride_m`` past the centre toward the gate, or through the gate when the
centre is within ``drive_stride_m`` of it (``push``). r_a is in particle diameters. The
strokes are tracked by the MPC (``mpc_direct.track_with_mpc``). N and the centre are taken
over every particle in the scene (the global centre of mass of the paper), not only the
group the task planner picked. A drive whose centre lies beside the opening, against a
gate wall, becomes the plough sweep along the wall of ``mpc_direct.wall_sweep`` (a straight
stroke there would put the crossbar into the wall), and so does the collection of a
particle there (pushing it toward the centre from behind is impossible: behind it is the
wall). A collected particle that a stroke did not move (under the table edge, say) is left
out of the rule from then on (``mpc_direct.StallGuard``), else the rule would choose it
forever.

Why r_a = 0.5 diameters by default: Strömbom's sheep attract each other, so a flock within
f_N gathers itself; candies do not. With r_a = 1 diameter f_N is 3.7 compact-pile radii at
N = 74 and the rule drove through the empty middle of scattered groups. At 0.5 diameters
f_N is about 2 compact radii (74..140 particles). A drive that moved nothing (the centre did
not change) is followed by a forced collect of the farthest particle.

Parameters (``params``): ``r_a_diameters`` (0.5), ``drive_stride_m`` (0.12), ``behind_m``
(0.02), ``pre_gate_m`` (0.05), ``through_m`` (0.02), ``mpc_chunks`` (4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from planner.errors import InvalidInput
from planner.strategies.base import Motion, MotionRequest, Strategy, StrategyContext
from planner.strategies.mpc_direct import (
    StallGuard,
    behind,
    clear_of_walls,
    compact_radius,
    direct_pass,
    gate_points,
    in_wall_zone,
    param,
    scene_points,
    straight_push,
    tracked_motion,
    unit,
    wall_side,
)
from planner.workspace import Workspace


def collect_threshold(n: int, r_a_m: float) -> float:
    """Strömbom's f_N = r_a * N^(2/3) (metres for r_a in metres)."""
    return r_a_m * n ** (2.0 / 3.0)


def drive_offset(n: int, r_a_m: float) -> float:
    """Distance (m) of the drive point behind the centre: r_a * sqrt(N)."""
    return r_a_m * math.sqrt(n)


@dataclass(frozen=True)
class Waypoint:
    """One decision of the rule: ``mode`` ("collect"/"drive"), the tool ``path`` (m, 2), the
    ``kind`` of stroke ("herd"/"push") and the ``target`` (2,): the particle collected or the
    centre driven."""

    mode: str
    path: np.ndarray
    kind: str
    target: np.ndarray


def strombom_waypoint(
    points: np.ndarray,
    ws: Workspace,
    radius_m: float,
    r_a_diameters: float = 0.5,
    drive_stride_m: float = 0.12,
    behind_m: float = 0.02,
    pre_gate_m: float = 0.05,
    through_m: float = 0.02,
    force_collect: bool = False,
) -> Waypoint:
    """The collect/drive rule for particle centres ``points`` (n, 2), table frame, metres;
    ``force_collect`` collects the farthest particle even within f_N.

    Raises:
        InvalidInput: no points, or a non-positive r_a or stride.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[0] == 0 or pts.shape[1] != 2:
        raise InvalidInput(f"points must be (n >= 1, 2), got {pts.shape}")
    if not (r_a_diameters > 0 and drive_stride_m > 0):
        raise InvalidInput(
            f"r_a_diameters and drive_stride_m must be > 0, got {r_a_diameters}, {drive_stride_m}"
        )
    n = pts.shape[0]
    r_a = r_a_diameters * 2.0 * radius_m
    c = pts.mean(axis=0)
    dist = np.linalg.norm(pts - c, axis=1)
    far_i = int(np.argmax(dist))
    if force_collect or dist[far_i] > collect_threshold(n, r_a):
        far = pts[far_i]
        start = clear_of_walls(behind(far, c, radius_m + behind_m), c, ws)
        end = c + compact_radius(n, radius_m) * unit(far - c, np.array([-1.0, 0.0]))
        return Waypoint("collect", np.vstack([start, end]), "herd", far)
    aim = gate_points(ws, pre_gate_m)[0]
    u = unit(c - aim, np.array([-1.0, 0.0]))
    extent = float(np.max((pts - c) @ u)) + radius_m + behind_m
    start = clear_of_walls(c + max(drive_offset(n, r_a), extent) * u, aim, ws)
    if np.linalg.norm(c - aim) <= drive_stride_m:
        return Waypoint("drive", straight_push(start, ws, pre_gate_m, through_m), "push", c)
    end = c - drive_stride_m * u
    return Waypoint("drive", np.vstack([start, end]), "herd", c)


class StrombomStrategy(Strategy):
    """Strömbom's collect/drive heuristic as a tool waypoint rule."""

    name: ClassVar[str] = "strombom"

    def __init__(self, ctx: StrategyContext) -> None:
        super().__init__(ctx)
        self.guard = StallGuard()
        self.drive_guard = StallGuard()

    def _rule(self, points: np.ndarray, radius: float, force: bool = False) -> Waypoint:
        ctx = self.ctx
        return strombom_waypoint(
            points,
            ctx.workspace,
            radius,
            param(ctx, "r_a_diameters", 0.5),
            param(ctx, "drive_stride_m", 0.12),
            param(ctx, "behind_m", 0.02),
            param(ctx, "pre_gate_m", 0.05),
            param(ctx, "through_m", 0.02),
            force,
        )

    def plan(self, request: MotionRequest) -> Motion:
        ctx = self.ctx
        radius = float(request.scene.particle_radius)
        points = self.guard.usable(scene_points(request.scene))
        wp = self._rule(points, radius)
        if wp.mode == "collect" and self.guard.stalled(wp.target):
            points = self.guard.usable(points)  # the outlier did not move: leave it out
            wp = self._rule(points, radius)
        if wp.mode == "drive" and self.drive_guard.stalled(wp.target):
            wp = self._rule(points, radius, force=True)  # the drive moved nothing: collect
        if wp.mode == "drive" and wall_side(points, ctx.workspace):
            return direct_pass(ctx, request.arm, points, radius, wp.kind)
        if wp.mode == "collect" and in_wall_zone(wp.target, ctx.workspace):
            return direct_pass(ctx, request.arm, wp.target[None], radius, "push")
        return tracked_motion(wp.kind, request.arm, wp.path, ctx, int(param(ctx, "mpc_chunks", 4)))
