"""``landmark``: orbital construction around the gate landmark, after Vardy 2019.

Source: Vardy, "Landmark-guided shape formation by a swarm of robots", DARS 2016 / Springer
Proc. Adv. Robotics 6 (2018; the paper's reference [vardy2019landmark]) - "orbital
construction": a scalar field is computed from a landmark, each robot follows the field's
iso-contour at a level tau, and its plough nudges objects lying outside the contour inward,
so the objects are moulded into the shape of the contour.

Here the field is the distance to the gate, so its iso-contours are arcs around the gate.
Each motion is one orbit segment: the tooltip sweeps the arc of radius tau (plus the plough's
reach) across the angular extent of the particles seen from the gate, with the crossbar
turned ``plough_deg`` inward from the direction of travel, so particles it meets are
deflected toward the gate. Orbits alternate direction; tau shrinks by ``shrink_m`` after each
orbit (and never exceeds what the particles need), and once it is at ``tau_min_m`` the group
is pushed through the gate by a direct pass (``mpc_direct.direct_pass``: an MPC-tracked
straight push, or a sweep along the wall for particles beside the opening), after which the
orbits start again from the particles left.

Simplified: one tool instead of a swarm, one orbit per motion instead of continuous
circling, and a tilted T-bar as the plough. The orbits are not refined by the MPC - its
unicycle model ties the crossbar to the direction of travel, which the tilted plough breaks
- so they keep ``wall_gap_m`` from the gate walls' plane instead (``refined`` is None); the
final pushes are refined.

Parameters (``params``): ``plough_deg`` (45), ``shrink_m`` (0.03), ``tau_min_m`` (0.10),
``wall_gap_m`` (0.07), ``arc_step_m`` (0.01), ``alternate`` (1: alternate the orbit direction;
0: always clockwise), plus the push parameters of ``mpc_direct``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from planner.errors import InvalidInput
from planner.geometry import point_segment_distance
from planner.strategies.base import Motion, MotionRequest, Strategy, StrategyContext
from planner.strategies.mpc_direct import direct_pass, param, scene_points
from planner.strategies.paths import make_motion
from planner.stroke.value import StrokeSettings
from planner.workspace import Workspace


@dataclass(frozen=True)
class Orbit:
    """One orbit segment around the gate.

    Attributes:
        tau: iso-contour level (m from the gate) the plough's inner end follows.
        path: (m, 2) tooltip path, table frame, metres.
        headings: (m,) tool headings (radians): the crossbar lies perpendicular to them.
        angles: (start, end) polar angles of the sweep about the gate (radians).
    """

    tau: float
    path: np.ndarray
    headings: np.ndarray
    angles: tuple[float, float]


def polar_about(points: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(radii, angles in [0, 2 pi)) of ``points`` (n, 2) about ``centre`` (2,)."""
    d = points - centre
    return np.linalg.norm(d, axis=1), np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * math.pi)


def feasible_angles(radius_m: float, ws: Workspace, wall_gap_m: float) -> tuple[float, float]:
    """Polar angles (about the gate) where a point at ``radius_m`` stays ``wall_gap_m`` short of
    the gate plane: x <= gate_x - wall_gap_m, i.e. |angle - pi| <= arccos(wall_gap / r).

    Raises:
        InvalidInput: the radius does not reach past ``wall_gap_m``.
    """
    if radius_m <= wall_gap_m:
        raise InvalidInput(f"orbit radius {radius_m:.3f} m must exceed wall_gap_m {wall_gap_m}")
    half = math.acos(wall_gap_m / radius_m)
    return math.pi - half, math.pi + half


def sweep_window(
    r_tip: float, span: tuple[float, float], ws: Workspace, wall_gap_m: float, edge_m: float
) -> tuple[float, float]:
    """The part of the arc ``span`` (angles about the gate, radians) of radius ``r_tip`` that
    keeps ``wall_gap_m`` from the gate plane and ``edge_m`` inside the table edges (so the
    plough never sweeps particles off the table): the longest feasible run overlapping it.

    Raises:
        InvalidInput: no feasible part of the arc overlaps ``span``.
    """
    lo, hi = feasible_angles(r_tip, ws, wall_gap_m)
    a = np.linspace(lo, hi, max(3, int((hi - lo) / math.radians(0.25)) + 1))
    xy = ws.gate + r_tip * np.column_stack([np.cos(a), np.sin(a)])
    ok = (xy[:, 0] >= ws.table_x[0] + edge_m) & (xy[:, 1] >= ws.table_y[0] + edge_m)
    ok &= xy[:, 1] <= ws.table_y[1] - edge_m
    ok &= (a >= span[0]) & (a <= span[1])
    best: tuple[float, float] | None = None
    i = 0
    while i < a.size:
        if not ok[i]:
            i += 1
            continue
        j = i
        while j + 1 < a.size and ok[j + 1]:
            j += 1
        if best is None or a[j] - a[i] > best[1] - best[0]:
            best = (float(a[i]), float(a[j]))
        i = j + 1
    if best is None:
        raise InvalidInput(f"no orbit of radius {r_tip:.3f} m over the particles fits the table")
    return best


def orbit_path(
    points: np.ndarray,
    ws: Workspace,
    tau: float,
    clockwise: bool,
    plough_deg: float = 45.0,
    wall_gap_m: float = 0.07,
    arc_step_m: float = 0.01,
    edge_m: float = 0.09,
) -> Orbit:
    """The orbit segment at level ``tau`` over the angular extent of ``points`` (n, 2).

    The tooltip runs on the arc of radius tau + (L/2) cos(plough) about the gate, so the
    crossbar's inner end follows the iso-contour tau and the bar reaches L cos(plough)
    outward. The sweep covers the particles' polar angles plus half a bar length each side,
    cut to the part of the arc that keeps the wall gap and the tooltip ``edge_m`` inside the
    table edges (:func:`sweep_window`; the bar reaches 5 cm and the particles it deflects
    slide on beyond it, so closer to the edge they were swept off the table);
    it starts at the first point where the bar can touch down clear of the particles;
    ``clockwise`` picks the direction.

    Raises:
        InvalidInput: no part of the arc over the particles is feasible.
    """
    g = ws.gate
    beta = math.radians(plough_deg)
    half_bar = ws.tool_length_m / 2
    r_tip = tau + half_bar * math.cos(beta)
    _, ang = polar_about(points, g)
    margin = half_bar / r_tip
    span = (float(ang.min()) - margin, float(ang.max()) + margin)
    if span[1] - span[0] < 4 * margin:  # a narrow group still gets two bar widths of sweep
        mid = 0.5 * (span[0] + span[1])
        span = (mid - 2 * margin, mid + 2 * margin)
    a0, a1 = sweep_window(r_tip, span, ws, wall_gap_m, edge_m)
    if clockwise:
        a0, a1 = a1, a0
    steps = max(2, int(math.ceil(abs(a1 - a0) * r_tip / arc_step_m)) + 1)
    a = np.linspace(a0, a1, steps)
    path = g + r_tip * np.column_stack([np.cos(a), np.sin(a)])
    travel = a + (-math.pi / 2 if clockwise else math.pi / 2)  # tangent direction
    inward = -1.0 if clockwise else 1.0  # turning toward the gate
    headings = travel + inward * beta
    first = _first_clear_landing(path, headings, points, ws)
    a, path, headings = a[first:], path[first:], headings[first:]
    return Orbit(tau, path, headings, (float(a[0]), a1))


def _first_clear_landing(
    path: np.ndarray, headings: np.ndarray, points: np.ndarray, ws: Workspace
) -> int:
    """Index of the first arc point where the tool can touch down: the twin lowers the bar
    ``back_off_m`` behind the point (against its heading), and a bar landing on particles
    throws them about (off the table at an edge). The bar there must clear every particle.

    Raises:
        InvalidInput: no point of the arc before its last two is clear.
    """
    back = StrokeSettings().back_off_m
    half = ws.tool_length_m / 2
    need = ws.particle_radius_m + 0.005
    for i in range(max(path.shape[0] - 2, 1)):
        d = np.array([math.cos(headings[i]), math.sin(headings[i])])
        centre = path[i] - back * d
        bar = half * np.array([-d[1], d[0]])
        if float(np.min(point_segment_distance(points, centre - bar, centre + bar))) > need:
            return i
    raise InvalidInput("no particle-free point to touch down on along the orbit")


def initial_tau(points: np.ndarray, ws: Workspace, plough_deg: float) -> float:
    """The first level: the bar's outer end reaches the farthest particle."""
    radii, _ = polar_about(points, ws.gate)
    reach = ws.tool_length_m * math.cos(math.radians(plough_deg))
    return float(radii.max()) - reach + ws.particle_radius_m


class LandmarkStrategy(Strategy):
    """Orbits of shrinking iso-contours of the distance to the gate, then a push through."""

    name: ClassVar[str] = "landmark"

    def __init__(self, ctx: StrategyContext) -> None:
        super().__init__(ctx)
        self.tau: float | None = None
        self.orbits = 0

    def plan(self, request: MotionRequest) -> Motion:
        ctx, ws = self.ctx, self.ctx.workspace
        pts = scene_points(request.scene)
        plough = param(ctx, "plough_deg", 45.0)
        tau_min = param(ctx, "tau_min_m", 0.10)
        wall_gap = param(ctx, "wall_gap_m", 0.07)
        needed = initial_tau(pts, ws, plough)
        self.tau = needed if self.tau is None else min(self.tau, needed)
        if self.tau <= tau_min:
            self.tau = None  # the next motion starts a new round of orbits
            group = np.asarray(request.group.particles, dtype=float)
            return direct_pass(ctx, request.arm, group, float(request.scene.particle_radius))
        try:
            orbit = orbit_path(
                pts,
                ws,
                max(self.tau, tau_min),
                clockwise=self.orbits % 2 == 1 or not param(ctx, "alternate", 1),
                plough_deg=plough,
                wall_gap_m=wall_gap,
                arc_step_m=param(ctx, "arc_step_m", 0.01),
            )
        except InvalidInput:  # no orbit fits on the table here: shrink, and pass directly
            self.tau = max(self.tau - param(ctx, "shrink_m", 0.03), tau_min)
            group = np.asarray(request.group.particles, dtype=float)
            return direct_pass(ctx, request.arm, group, float(request.scene.particle_radius))
        self.orbits += 1
        self.tau = max(self.tau - param(ctx, "shrink_m", 0.03), tau_min)
        return make_motion("herd", request.arm, orbit.path, ctx, headings=orbit.headings,
                           candidates=(orbit.path,), selected=0)  # fmt: skip
