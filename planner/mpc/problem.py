"""The MPC's nonlinear program, built once as a parametric CasADi NLP (table frame, SI units).

Sections, in the order of the casadi race-car example: variables, parameters, dynamics,
objective, constraints. The problem is

    min_u  sum_k ||p_k - p_ref,k||^2 q_pos + q_theta (2 sin((theta_k - theta_ref,k)/2))^2
                 + ||u_k||_R^2 + ||u_k - u_{k-1}||_Rd^2            (x q_terminal at k = H)
    s.t.   x_{k+1} = f(x_k, u_k)   (unicycle, midpoint heading, straight chord per step)
           x_0 = start,  v_min <= v <= v_max,  |omega| <= omega_max
           d(point, wall) >= r  for the tooltip and both crossbar ends at every k >= 1,
           d(wall end, crossbar) >= r  for both ends of every wall at every k >= 1,

which is the paper's cost ||chi - chi_ref||_Q^2 + ||u||_R^2 with g(chi) >= 0, plus input-rate
smoothing. Decision variables are stage-ordered ``[x_0, u_0, x_1, u_1, ..., x_H]`` and the
constraints ``[(dynamics_0, x_0 - start), (dynamics_k, walls(x_k)) for 0 < k < H, walls(x_H)]``
so that structure-exploiting solvers (fatrop) can detect the stages.

Smooth wall distance (valid, not approximate): for a wall a-b with unit direction u and length
L, the along-wall coordinate s = (p - a).u is clamped by ``s + sp(-s) - sp(s - L)`` with the
softplus ``sp(z) = delta ln(1 + e^(z/delta))``. That differs from the exact clamp by less than
``delta ln 2``, so the distance to the clamped point over-estimates the true distance by less
than ``delta ln 2`` (triangle inequality); the constraint therefore asks for
``r + delta ln 2``. ``r`` itself covers the straight chords between samples: a point moving
a chord of length l between two samples both at distance >= sqrt(c^2 + (l/2)^2) from a
segment stays at distance >= c (the worst case is a wall end at the chord's middle), and l is
bounded by ``dt v_max`` for the tooltip and ``dt (v_max + omega_max L_tool / 2)`` for a
crossbar end (and for any point of the bar, which bounds the wall-end-to-bar terms).

The wall-end terms close a gap the three tool points leave: the gate's opening edge could
otherwise sit on the crossbar between the tooltip and an end while all three points keep
their distance. Together the five terms bound the bar-to-wall segment distance at the samples
(a bar crossing a wall's interior would need a wall end or a tool point to pass through first).
The bar's sweep between samples is covered only through the chord margins of these points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.mpc.settings import MPCSettings

NX = 3  # tooltip state [x, y, theta]
NU = 2  # input [v, omega]
NZ = NX + NU  # stage state z = [x, y, theta, v_prev, omega_prev]: the last input rides along
G_SCALE_M = 0.01  # wall constraints are in units of this length (1 cm), to be O(1)
POINTS_PER_WALL = 5  # tooltip, two crossbar ends (to the wall), two wall ends (to the bar)
DIST_EPS_M = 1e-5  # regularisation of sqrt in the distance; added to the margin
SOFT_MIN_M = 5e-4
"""Width of the soft minimum that merges a wall's five margins into one row (conservative by
at most ``SOFT_MIN_M ln 5`` = 0.8 mm, and only where several margins are equally small)."""


@dataclass(frozen=True, eq=False)
class MPCProblem:
    """A built NLP and what is needed to feed it.

    Attributes:
        nlp: ``{"x", "p", "f", "g"}`` SX expressions for ``casadi.nlpsol``.
        n_w, n_p, n_g: sizes of decision vector, parameter vector, constraint vector.
        lbw, ubw: (n_w,) bounds on the decision vector (the start stage left free here; see
            :meth:`bounds`, which fixes it per call).
        lbg, ubg: (n_g,) constraint bounds.
        equality: (n_g,) bool, True for equality constraints (fatrop needs it).
        g_per_stage: constraints per stage k = 1..H-1 (dynamics then walls); stage 0 holds
            only its dynamics and stage H only walls (for shifting duals).
        n_path: wall constraints per stage k >= 1.
        gn_hessian: Gauss-Newton Hessian of the Lagrangian for sqpmethod.
        dyn_hessian: Hessian of the Lagrangian without the wall rows' curvature: exact for
            the cost and the dynamics (whose multipliers are large when the target is far,
            which the Gauss-Newton model misses), for sqpmethod with convexification.
    """

    settings: MPCSettings
    nlp: dict
    n_w: int
    n_p: int
    n_g: int
    lbw: np.ndarray
    ubw: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    equality: np.ndarray
    g_per_stage: int
    n_path: int
    gn_hessian: ca.Function
    dyn_hessian: ca.Function

    def bounds(self, start: np.ndarray, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Decision-vector bounds (lbw, ubw) with the start stage fixed to ``start``
        (3,) and ``u_prev`` (2,): the start is a bound, not a constraint row, so every QP
        keeps the optimal-control structure (stage 0 without path constraints)."""
        lb, ub = self.lbw.copy(), self.ubw.copy()
        z0 = np.concatenate([start, u_prev])
        lb[:NZ] = z0
        ub[:NZ] = z0
        return lb, ub

    def pack_params(
        self, reference: np.ndarray, walls: np.ndarray, r_tip: object, r_end: object
    ) -> np.ndarray:
        """Parameter vector (n_p,).

        Args:
            reference: (H, 3) reference states for k = 1..H.
            walls: (k, 2, 2) wall segments, k <= max_walls.
            r_tip, r_end: (H,) or scalar radii (m) the tooltip and the crossbar must keep from
                every wall at states 1..H (``tightened_radii`` of the clearance, or the
                ramp of ``planner.mpc.clearance.stage_radii``).
        """
        s = self.settings
        w = np.zeros((s.max_walls, 4))
        w[:, 2] = 1.0  # a harmless unit segment in unused slots
        active = np.zeros(s.max_walls)
        k = walls.shape[0]
        w[:k] = walls.reshape(k, 4)
        active[:k] = 1.0
        H = s.horizon
        tip = np.broadcast_to(np.asarray(r_tip, dtype=float), (H,))
        end = np.broadcast_to(np.asarray(r_end, dtype=float), (H,))
        return np.concatenate([reference.reshape(-1), w.reshape(-1), active, tip, end])

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Split a decision vector into states (H+1, 3) and controls (H, 2)."""
        H = self.settings.horizon
        body = w[: H * (NZ + NU)].reshape(H, NZ + NU)
        last = w[H * (NZ + NU) :].reshape(1, NZ)
        states = np.vstack([body[:, :NX], last[:, :NX]])
        return states, body[:, NZ:].copy()

    def pack(self, states: np.ndarray, controls: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`unpack` (``u_prev`` (2,): the input before the horizon, carried
        in stage 0's state)."""
        prev = np.vstack([u_prev[None, :], controls])  # input carried into each stage
        z = np.hstack([states, prev])
        body = np.hstack([z[:-1], controls]).reshape(-1)
        return np.concatenate([body, z[-1]])


def _softplus(z: ca.SX, delta: float) -> ca.SX:
    """Numerically safe ``delta * ln(1 + exp(z / delta))`` (smooth, exact identity)."""
    return ca.fmax(z, 0) + delta * ca.log1p(ca.exp(-ca.fabs(z) / delta))


def smooth_wall_distance_sq(p: ca.SX, wall: ca.SX, delta: float) -> ca.SX:
    """Squared distance from ``p`` (2,) to a smoothly clamped point of ``wall`` (4,) = a, b."""
    a, b = wall[0:2], wall[2:4]
    ab = b - a
    length = ca.sqrt(ca.dot(ab, ab))
    u = ab / length
    s = ca.dot(p - a, u)
    sc = s + _softplus(-s, delta) - _softplus(s - length, delta)
    q = a + sc * u
    return ca.sumsqr(p - q)


def tightened_radii(settings: MPCSettings, clearance: ca.SX | float) -> tuple:
    """Radii (tooltip, crossbar end) the constraints ask for, given the requested clearance."""
    s = settings
    v_bound = max(abs(s.v_min_mps), s.v_max_mps)
    chord_tip = s.dt_s * v_bound
    chord_end = s.dt_s * (v_bound + s.omega_max_rps * s.tool_length_m / 2)
    smooth = s.smoothing_m * math.log(2.0) * 1.001 + DIST_EPS_M
    r_tip = ca.sqrt(clearance**2 + (chord_tip / 2) ** 2) + smooth
    r_end = ca.sqrt(clearance**2 + (chord_end / 2) ** 2) + smooth
    return r_tip, r_end


def wall_margins(
    x: ca.SX, wall: ca.SX, r_tip: ca.SX, r_end: ca.SX, settings: MPCSettings
) -> list[ca.SX]:
    """The five clearance margins of the tool at state ``x`` to ``wall`` (4,), in units of
    ``G_SCALE_M``, each >= 0 when kept: tooltip and both crossbar ends to the wall, and both
    wall ends to the crossbar (so no wall end pokes into the bar between the tooltip and an
    end; with the three points this bounds the bar-to-wall segment distance)."""
    half = settings.tool_length_m / 2
    normal = ca.vertcat(-ca.sin(x[2]), ca.cos(x[2]))
    left, right = x[0:2] + half * normal, x[0:2] - half * normal
    bar = ca.vertcat(left, right)

    def margin(d2: ca.SX, rad: ca.SX) -> ca.SX:
        dist = ca.sqrt(d2 + DIST_EPS_M**2)  # smooth at d = 0, over-estimates by < eps
        return (dist - rad) / G_SCALE_M

    out = [
        margin(smooth_wall_distance_sq(pt, wall, settings.smoothing_m), rad)
        for pt, rad in ((x[0:2], r_tip), (left, r_end), (right, r_end))
    ]
    for end in (wall[0:2], wall[2:4]):
        out.append(margin(smooth_wall_distance_sq(end, bar, settings.smoothing_m), r_end))
    return out


def soft_min(values: list[ca.SX], width: float) -> ca.SX:
    """Smooth lower bound of ``min(values)``: ``-width ln sum exp(-v / width)``, which lies
    in ``[min - width ln n, min]``, so ``soft_min >= 0`` implies every value >= 0 (shifted by
    the exact minimum for numerical safety; the shift cancels in value and derivative)."""
    lo = values[0]
    for v in values[1:]:
        lo = ca.fmin(lo, v)
    total = ca.exp(-(values[0] - lo) / width)
    for v in values[1:]:
        total += ca.exp(-(v - lo) / width)
    return lo - width * ca.log(total)


def step(x: ca.SX, u: ca.SX, dt: float) -> ca.SX:
    """Unicycle step with midpoint heading: the tooltip moves on a straight chord."""
    th_mid = x[2] + 0.5 * dt * u[1]
    return ca.vertcat(
        x[0] + dt * u[0] * ca.cos(th_mid), x[1] + dt * u[0] * ca.sin(th_mid), x[2] + dt * u[1]
    )


def build_problem(settings: MPCSettings) -> MPCProblem:
    """Build the parametric NLP for ``settings`` (no solver yet; see ``planner.mpc.solver``)."""
    s = settings
    H, nw_slots = s.horizon, s.max_walls

    # --- variables: stage-ordered [z_0, u_0, z_1, u_1, ..., z_H] ------------------------
    Z = [ca.SX.sym(f"z{k}", NZ) for k in range(H + 1)]
    U = [ca.SX.sym(f"u{k}", NU) for k in range(H)]
    w_parts: list[ca.SX] = []
    for k in range(H):
        w_parts += [Z[k], U[k]]
    w_parts.append(Z[H])
    w = ca.vertcat(*w_parts)

    # --- parameters ------------------------------------------------------------------------
    p_ref = ca.SX.sym("ref", NX * H)
    p_walls = ca.SX.sym("walls", 4 * nw_slots)
    p_active = ca.SX.sym("active", nw_slots)
    p_rtip = ca.SX.sym("r_tip", H)  # radius asked of the tooltip at states 1..H
    p_rend = ca.SX.sym("r_end", H)  # radius asked of the crossbar (ends, and to wall ends)
    p = ca.vertcat(p_ref, p_walls, p_active, p_rtip, p_rend)

    # --- objective (as residuals r, f = |r|^2, for a Gauss-Newton Hessian); every residual
    # depends on one stage only (the rate term reads the carried input), so the Hessian is
    # block diagonal by stage, as structure-exploiting QP solvers (HPIPM) need ------------
    res: list[ca.SX] = []
    for k in range(H):
        ref = p_ref[NX * k : NX * (k + 1)]
        x = Z[k + 1]
        scale = math.sqrt(s.q_terminal if k == H - 1 else 1.0)
        res.append(scale * math.sqrt(s.q_pos) * (x[0:2] - ref[0:2]))
        res.append(scale * math.sqrt(s.q_theta) * 2 * ca.sin((x[2] - ref[2]) / 2))
        res.append(ca.vertcat(math.sqrt(s.r_v) * U[k][0], math.sqrt(s.r_omega) * U[k][1]))
        du = U[k] - Z[k][NX:]
        res.append(ca.vertcat(math.sqrt(s.r_dv) * du[0], math.sqrt(s.r_domega) * du[1]))
    r = ca.vertcat(*res)
    f = ca.sumsqr(r)

    # --- dynamics and wall constraints, stage ordered: (dynamics_k, path_k) ----------------
    def wall_terms(x: ca.SX, r_tip: ca.SX, r_end: ca.SX) -> list[ca.SX]:
        out = []
        for j in range(nw_slots):
            margins = wall_margins(x, p_walls[4 * j : 4 * (j + 1)], r_tip, r_end, s)
            if s.merge_wall_rows:
                margins = [soft_min(margins, SOFT_MIN_M / G_SCALE_M)]
            out += [p_active[j] * m for m in margins]
        return out

    rows_per_wall = 1 if s.merge_wall_rows else POINTS_PER_WALL
    n_path = rows_per_wall * nw_slots
    g_parts: list[ca.SX] = []
    lbg: list[float] = []
    ubg: list[float] = []
    eq: list[bool] = []
    for k in range(H + 1):
        if k < H:
            nxt = ca.vertcat(step(Z[k][:NX], U[k], s.dt_s), U[k])
            g_parts.append(Z[k + 1] - nxt)
            lbg += [0.0] * NZ
            ubg += [0.0] * NZ
            eq += [True] * NZ
        if k > 0:
            g_parts += wall_terms(Z[k], p_rtip[k - 1], p_rend[k - 1])
            lbg += [0.0] * n_path
            ubg += [math.inf] * n_path
            eq += [False] * n_path
    g = ca.vertcat(*g_parts)

    # Gauss-Newton Hessian of the Lagrangian: 2 lam_f J_r^T J_r (constraint curvature left out),
    # positive semidefinite, so the SQP's QPs stay convex.
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", g.numel())
    J = ca.jacobian(r, w)
    hess = 2 * lam_f * ca.mtimes(J.T, J)
    if s.hessian_reg > 0:  # a Levenberg-Marquardt-like damping of the GN steps
        hess = hess + s.hessian_reg * ca.SX.eye(w.numel())
    hess_fn = ca.Function(
        "nlp_hess_l", [w, p, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]
    )
    # The same with the exact curvature of the cost and of the dynamics rows (cheap: the wall
    # rows' second derivatives are most of the exact Hessian's cost and are left out).
    dyn_rows = [i for i, e in enumerate(eq) if e]
    lag = lam_f * f + ca.dot(lam_g[dyn_rows], g[dyn_rows])
    dyn_fn = ca.Function(
        "nlp_hess_l",
        [w, p, lam_f, lam_g],
        [ca.hessian(lag, w)[0]],
        ["x", "p", "lam_f", "lam_g"],
        ["hess_gamma_x_x"],
    )

    # --- bounds (the start stage is fixed per call by MPCProblem.bounds) -------------------
    lb_stage = [-math.inf] * NZ + [s.v_min_mps, -s.omega_max_rps]
    ub_stage = [math.inf] * NZ + [s.v_max_mps, s.omega_max_rps]
    lbw = np.array(lb_stage * H + [-math.inf] * NZ)
    ubw = np.array(ub_stage * H + [math.inf] * NZ)

    return MPCProblem(
        settings=s,
        nlp={"x": w, "p": p, "f": f, "g": g},
        n_w=int(w.numel()),
        n_p=int(p.numel()),
        n_g=int(g.numel()),
        lbw=lbw,
        ubw=ubw,
        lbg=np.array(lbg),
        ubg=np.array(ubg),
        equality=np.array(eq, dtype=bool),
        g_per_stage=NZ + n_path,
        n_path=n_path,
        gn_hessian=hess_fn,
        dyn_hessian=dyn_fn,
    )
