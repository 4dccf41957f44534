"""CasADi solver construction for the MPC problem, with an outer deadline and warm starts.

Solver comparison (H = 50, tooltip + both crossbar ends kept off the two gate walls; warm =
receding-horizon steps started from the previous solution with shifted primal and dual
variables; this 2-core machine shared with other jobs, load 7-17, so absolute times drift 2-3x;
medians; measured 2026-12-13 with scratch scripts and ``benchmarks/bench_mpc.py``):

| variant                                       | first solve | warm median | warm ok |
|-----------------------------------------------|-------------|-------------|---------|
| casadi.Opti + ipopt, built per call           | 2.9-3.1 s   | -           | 5/5     |
| casadi.Opti + ipopt, built once, cold solves  | 246-434 ms  | -           | 10/10   |
| nlpsol ipopt (exact Hessian, warm_start_init) | 48-54 ms    | 26-36 ms    | 30/30   |
| sqpmethod + qrqp, exact Hessian               | failed      | 321 ms      | 0/20    |
| sqpmethod + qrqp, Gauss-Newton Hessian        | 4-23 ms     | 2.8-7.5 ms  | 30/30   |
| sqpmethod + osqp, Gauss-Newton                | 49 ms       | 73 ms, max 3.8 s | 15/20 |
| sqpmethod + daqp, Gauss-Newton                | 11 ms       | 2.0 ms      | 0/20 (line search) |
| sqpmethod + hpipm                             | structure detection rejects the problem |
| fatrop (structure_detection="auto")           | 311 ms      | 194 ms      | 0/20    |
| sqpmethod + qrqp GN, gcc -O1 code generation  | 11.4 vs 12.1 ms uncompiled (same run) | | |

On the 217 problems recorded from demo episodes (``benchmarks/bench_mpc.py``, 2026-12-16, load
average 26 on the 2 cores, so absolute times are inflated several-fold): GN-SQP warm p50 /
p95 / max 86 / 1485 / 2153 ms, 71.9 % optimal; cold Opti + ipopt (expand=True) 252 / 2888 /
14727 ms, 86.6 %; nlpsol ipopt cold 248 / 2730 / 10604 ms, 85.7 % (ratios 2.9x / 1.9x / 6.8x
and 2.9x / 1.8x / 4.9x). GN-SQP fails mostly with ``Maximum_Iterations_Exceeded`` on
large-residual problems (a "segment" target far away, a start near a wall): there the
Gauss-Newton model misses the curvature and the line search backtracks every step.

Code generation saves only ~6 % here (the QP dominates, not function evaluation) and costs
~110 s of gcc for H = 50 on the loaded machine, so it is off by default
(``MPCSettings.codegen``, cached on disk by ``planner.mpc.codegen``). Where GN-SQP is weak:
the constant ("segment") reference over long multi-segment paths or with a start heading far
from the path (large residuals, large multipliers whose curvature GN ignores): it then stops
after ``max_iter`` and the ipopt fallback solves it (10-40x slower).

The exact Hessian of the non-convex wall constraints makes qrqp's QPs indefinite; the
Gauss-Newton Hessian (``2 J_r^T J_r`` of the least-squares cost, see ``mpc_problem``) keeps
them convex. Since 2026-12-16 (``docs/mpc.md``) the default is sqpmethod with HPIPM told the
stage structure (``qp_options``; 1-2 ms per QP against qrqp's 11-15 ms) and the exact
curvature of the cost and the dynamics, wall rows' curvature left out, convexified by
``eigen-clip`` (``MPCSettings(qpsol="hpipm", hessian="dynamics")``): the Gauss-Newton model
misses the dynamics rows' curvature, whose multipliers are large when the target is far.

Outer deadline: IPOPT's ``max_wall_time`` overshoots, so an ``iteration_callback`` checks a
monotonic clock after every iteration and asks the solver to stop; a single iteration (one QP)
cannot be interrupted, and the caller re-checks the elapsed time afterwards.

A solver object must not be used by two threads at once: ``MPCRefiner`` holds a lock.
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca

from planner.mpc.problem import NU, NZ, MPCProblem

# qrqp's default of 1000 active-set iterations let one QP run for 40 s when warm-started from
# another solver's multipliers; a bounded QP keeps the deadline check responsive.
QP_MAX_ITER = 100
HPIPM_INF = 1e3
"""Stand-in for an infinite bound in HPIPM's QPs (metres, radians, or centimetres of wall
margin: never reached on the table)."""
HPIPM_MU0 = 1.0
"""HPIPM's initial barrier parameter. CasADi's default (larger) cost 5-7 % more QP time on
the 217 recorded problems, and 1.0 solves one more of them within ``max_iter`` (172 -> 173,
none lost; solutions of the problems both solve agree to 4e-6; ``docs/mpc.md``)."""
CONVEXIFY_MARGIN = 1e-7
"""Smallest eigenvalue the convexified Hessian blocks keep (sqpmethod ``eigen-clip``)."""


class DeadlineCallback(ca.Callback):
    """Iteration callback that asks the NLP solver to stop once a deadline has passed."""

    def __init__(self, name: str, n_w: int, n_g: int, n_p: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": n_w, "lam_x": n_w, "g": n_g, "lam_g": n_g, "p": n_p, "lam_p": n_p}
        self.deadline = float("inf")
        self.stopped = False
        self.construct(name, {})

    def arm(self, deadline_monotonic_s: float) -> None:
        """Set the absolute deadline (``time.monotonic()`` seconds) for the next solve."""
        self.deadline = deadline_monotonic_s
        self.stopped = False

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        return ca.Sparsity.dense(self._sizes.get(name, 0))

    def eval(self, arg: Any) -> list[int]:
        if time.monotonic() > self.deadline:
            self.stopped = True
            return [1]
        return [0]


def qp_options(problem: MPCProblem) -> dict[str, Any]:
    """Options of sqpmethod's QP solver (``settings.qpsol``), quiet and bounded.

    HPIPM is told the stage structure of the decision vector ``[z_0, u_0, ..., z_H]``
    (NZ states and NU inputs per stage, none at the last) and of the constraints (stage 0:
    dynamics only; stages 1..H: ``n_path`` wall rows after the dynamics), see
    ``planner.mpc.problem``. Its infinite bounds are replaced by ``HPIPM_INF``: far beyond any
    value a state (m, rad) or a wall row (cm) takes on the table, so no such bound is ever
    active, while a true ``inf`` stalled HPIPM's interior point (100 iterations, no answer).
    Its interior point starts from the barrier parameter ``HPIPM_MU0``.
    """
    s = problem.settings
    if s.qpsol == "hpipm":
        H = s.horizon
        return {
            "N": H,
            "nx": [NZ] * (H + 1),
            "nu": [NU] * H + [0],
            "ng": [0] + [problem.n_path] * H,
            "inf": HPIPM_INF,
            "error_on_fail": False,
            "hpipm": {"mode": "speed", "iter_max": QP_MAX_ITER, "mu0": HPIPM_MU0},
        }
    return {
        "print_iter": False,
        "print_header": False,
        "error_on_fail": False,
        "max_iter": QP_MAX_ITER,
    }


def solver_options(name: str, problem: MPCProblem, callback: DeadlineCallback) -> dict:
    """nlpsol options for ``name`` ("sqpmethod", "ipopt" or "fatrop"), quiet."""
    s = problem.settings
    common: dict[str, Any] = {
        "print_time": False,
        "error_on_fail": False,
        "iteration_callback": callback,
    }
    if name == "sqpmethod":
        opts: dict[str, Any] = {
            **common,
            "qpsol": s.qpsol,
            "qpsol_options": qp_options(problem),
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "max_iter": s.max_iter,
            "tol_du": s.tol_du,
        }
        if s.hessian == "gauss-newton":
            opts["hess_lag"] = problem.gn_hessian
        else:
            opts["hess_lag"] = problem.dyn_hessian
            opts["convexify_strategy"] = "eigen-clip"
            opts["convexify_margin"] = CONVEXIFY_MARGIN
        return opts
    if name == "ipopt":
        return {
            **common,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": s.max_iter * 10,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.mu_init": 1e-4,
            "ipopt.warm_start_bound_push": 1e-6,
            "ipopt.warm_start_mult_bound_push": 1e-6,
        }
    return {
        **common,
        "structure_detection": "auto",
        "equality": problem.equality.tolist(),
        "fatrop": {"print_level": 0, "max_iter": s.max_iter * 10},
    }


def build_solver(name: str, problem: MPCProblem, callback: DeadlineCallback) -> ca.Function:
    """Create the nlpsol for ``problem`` (SX functions, no code generation)."""
    return ca.nlpsol(f"mpc_{name}", name, problem.nlp, solver_options(name, problem, callback))


def solver_stats(solver: ca.Function) -> dict:
    """``solver.stats()``, or a failed stand-in when CasADi cannot report them (sqpmethod
    raises on a return status without a name, seen after an HPIPM failure in its QP)."""
    try:
        return dict(solver.stats())
    except RuntimeError:
        return {"success": False, "return_status": "Unknown_Status", "iter_count": 0}


def solver_succeeded(name: str, stats: dict) -> bool:
    """Whether the solver reports convergence (not just an acceptable stop)."""
    if not stats.get("success", False):
        return False
    status = str(stats.get("return_status", ""))
    return status not in ("User_Requested_Stop", "Maximum_Iterations_Exceeded")
