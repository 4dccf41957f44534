"""Settings and result values of the MPC refiner (table frame, metres, radians, seconds)."""

from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass

import numpy as np

from planner.errors import InvalidInput

SOLVERS = ("sqpmethod", "ipopt", "fatrop")
QP_SOLVERS = ("hpipm", "qrqp")
HESSIANS = ("dynamics", "gauss-newton")
STATUSES = ("optimal", "infeasible", "timeout")


@dataclass(frozen=True)
class MPCSettings:
    """Horizon, model, weights, limits and solver of the tooltip MPC.

    The model is a unicycle for the tooltip: state [x, y, theta] (metres, radians, table frame;
    theta is the direction of travel), input [v, omega] (m/s, rad/s). The T-tool's crossbar of
    length ``tool_length_m`` is centred on the tooltip, perpendicular to theta.

    Attributes:
        horizon: number of control steps H (states H+1).
        dt_s: time step; the horizon covers ``horizon * dt_s`` seconds.
        q_pos: weight on squared position error (1/m^2 units folded in).
        q_theta: weight on heading error, applied as ``(2 sin(dtheta/2))^2`` (wrap-free).
        q_terminal: multiplier of the position/heading weights at the last state.
        r_v, r_omega: weights on squared inputs.
        r_dv, r_domega: weights on squared input changes (input-rate smoothing).
        v_min_mps, v_max_mps: bounds on v (the tool pushes forward, so v >= 0 by default).
        omega_max_rps: bound on |omega|.
        v_nominal_mps: least speed at which the reference advances along the path (raised
            up to 0.9 v_max so that the path fits into the horizon, see ``reference_speed``).
        clearance_m: default minimum distance of the tooltip and both crossbar ends to walls.
        tool_length_m: crossbar length (the paper's T-tool, 0.10 m in the default cell).
        smoothing_m: width of the smooth clamp of the point-to-segment distance; the
            constraint is tightened by ``smoothing_m * ln 2`` so the true distance still holds.
        max_walls: most walls one call may pass; the refiner builds problems with 2, 4, 8, ...
            wall slots on demand (unused slots are switched off), see ``wall_slots``.
        solver: ``"sqpmethod"`` (qrqp QPs, default), ``"ipopt"`` or ``"fatrop"``.
        fallback_solver: solver tried when the main one fails and time remains (or None).
        max_iter: iteration limit of sqpmethod (ipopt and fatrop get 10x: their iterations
            are cheaper steps of an interior-point method).
        deadline_s: outer wall-clock deadline of one ``refine`` call (all attempts).
        codegen: evaluate sqpmethod's NLP functions from C compiled with gcc, cached on disk
            (``planner.mpc.codegen``); the first use of a new problem shape compiles for a
            minute or so. ipopt/fatrop stay uncompiled.
        tol_du: sqpmethod's stationarity tolerance (cost units per decision unit). 1e-3
            (CasADi's default 1e-4 before 2026-12-25): on the 217 recorded problems the
            solutions both tolerances accept differ by at most 0.03 mm, and 4 more problems
            converge within ``max_iter`` (77.4 % -> 79.3 %, 8 % fewer iterations;
            ``docs/mpc.md``).
        qpsol: sqpmethod's QP solver: ``"hpipm"`` (Riccati-based interior point that uses
            the stage structure, default) or ``"qrqp"`` (CasADi's sparse active set).
        hessian: sqpmethod's Hessian: ``"dynamics"`` (exact curvature of the cost and of the
            dynamics, none of the wall rows, convexified blockwise by eigenvalue clipping;
            default) or ``"gauss-newton"`` (``2 J_r^T J_r`` of the cost residuals only).
        merge_wall_rows: one constraint row per wall and state (a soft minimum of its five
            margins, ``planner.mpc.problem.soft_min``) instead of five: 5x fewer inequality
            rows for the active-set QPs.
    """

    horizon: int = 50
    dt_s: float = 0.08
    q_pos: float = 100.0
    q_theta: float = 0.05
    q_terminal: float = 5.0
    r_v: float = 0.5
    r_omega: float = 0.002
    r_dv: float = 5.0
    r_domega: float = 0.02
    v_min_mps: float = 0.0
    v_max_mps: float = 0.15
    omega_max_rps: float = 1.5
    v_nominal_mps: float = 0.10
    clearance_m: float = 0.01
    tool_length_m: float = 0.10
    smoothing_m: float = 0.002
    max_walls: int = 16
    solver: str = "sqpmethod"
    fallback_solver: str | None = "ipopt"
    max_iter: int = 25
    deadline_s: float = 1.0
    codegen: bool = False
    merge_wall_rows: bool = True
    tol_du: float = 1e-3
    hessian_reg: float = 0.0
    qpsol: str = "hpipm"
    hessian: str = "dynamics"

    def __post_init__(self) -> None:
        if not isinstance(self.horizon, int) or isinstance(self.horizon, bool):
            raise InvalidInput(f"horizon must be an int 1..500, got {self.horizon!r}")
        if not 1 <= self.horizon <= 500:
            raise InvalidInput(f"horizon must be 1..500, got {self.horizon}")
        positive = (
            "dt_s",
            "q_pos",
            "v_max_mps",
            "omega_max_rps",
            "v_nominal_mps",
            "tool_length_m",
            "smoothing_m",
            "deadline_s",
            "tol_du",
        )
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InvalidInput(f"{name} must be a positive finite number, got {v!r}")
        nonneg = ("q_theta", "q_terminal", "r_v", "r_omega", "r_dv", "r_domega", "clearance_m")
        for name in nonneg:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise InvalidInput(f"{name} must be a finite number >= 0, got {v!r}")
        if not (math.isfinite(self.v_min_mps) and self.v_min_mps < self.v_max_mps):
            raise InvalidInput(
                f"v_min_mps must be finite and below v_max_mps={self.v_max_mps}, "
                f"got {self.v_min_mps}"
            )
        if self.r_v + self.r_dv <= 0 or self.r_omega + self.r_domega <= 0:
            raise InvalidInput("each input needs a positive effort or rate weight")
        if not 1 <= self.max_walls <= 64:
            raise InvalidInput(f"max_walls must be 1..64, got {self.max_walls}")
        if self.solver not in SOLVERS:
            raise InvalidInput(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.fallback_solver is not None and self.fallback_solver not in SOLVERS:
            raise InvalidInput(
                f"fallback_solver must be None or one of {SOLVERS}, got {self.fallback_solver!r}"
            )
        if self.qpsol not in QP_SOLVERS:
            raise InvalidInput(f"qpsol must be one of {QP_SOLVERS}, got {self.qpsol!r}")
        if self.hessian not in HESSIANS:
            raise InvalidInput(f"hessian must be one of {HESSIANS}, got {self.hessian!r}")
        if not 1 <= self.max_iter <= 10_000:
            raise InvalidInput(f"max_iter must be 1..10000, got {self.max_iter}")

    def digest(self) -> str:
        """Short hash of everything that shapes the built problem (the codegen cache key)."""
        keys = asdict(self)
        for k in ("deadline_s", "fallback_solver", "codegen", "clearance_m"):
            keys.pop(k)
        return hashlib.sha256(repr(sorted(keys.items())).encode()).hexdigest()[:16]


@dataclass(frozen=True, eq=False)
class RefinedTrajectory:
    """The refiner's answer for one call (table frame).

    Attributes:
        states: (H+1, 3) tooltip states [x, y, theta], metres and radians; ``states[0]`` is
            the start. With ``fallback`` these are the unrefined path resampled (not a plan
            the solver vouches for).
        controls: (H, 2) inputs [v, omega] (m/s, rad/s); zeros with ``fallback``.
        status: ``"optimal"`` (solver converged AND the independent clearance check passed),
            ``"infeasible"`` (no safe trajectory found) or ``"timeout"`` (outer deadline hit).
        min_clearance: smallest distance (m) from the tool to a wall: tooltip and crossbar
            ends over the states and the straight segments between them, and the crossbar
            segment at every state (inf without walls); see ``mpc_reference.min_clearance``.
        solve_time_s: wall-clock time of the call.
        fallback: True when ``states`` is the unrefined path rather than a solver result.
        solver: name of the solver that produced the result ("" for a fallback).
        iterations: NLP iterations of the last attempt.
    """

    states: np.ndarray
    controls: np.ndarray
    status: str
    min_clearance: float
    solve_time_s: float
    fallback: bool
    solver: str = ""
    iterations: int = 0

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise InvalidInput(f"status must be one of {STATUSES}, got {self.status!r}")
        for name in ("states", "controls"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
