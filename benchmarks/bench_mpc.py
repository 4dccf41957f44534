"""MPC speed on problems recorded from real episodes: our refiner against fair cold baselines.

Problems: ``tests/planner/data/mpc_problems.jsonl`` (every in-loop ``refine`` call of a few
demo episodes, kinematic and arms mode, recorded with ``SHEEPDOG_MPC_RECORD``; see
``planner.mpc.record``), or ``--problems FILE``. Each variant solves the same problems in the
same run, one after another:

  * ``refiner, warm``: ``MPCRefiner`` as the loop runs it: one refiner per recorded sequence
    (one episode), calls in their order, warm-started where the start carries over;
  * ``refiner, cold``: the same refiner with its warm start dropped before every call;
  * ``before: qrqp + Gauss-Newton, warm``: the refiner as it was before HPIPM and the
    cost+dynamics Hessian (``MPCSettings(qpsol="qrqp", hessian="gauss-newton")``), warm;
  * ``Opti + ipopt, expand=True``: the same NLP (cost, model, merged smooth wall rows, the same
    per-stage radii) as a ``casadi.Opti`` problem built once per wall count, solved cold per
    problem from the refiner's cold initial guess (ipopt defaults, quiet); and the same Opti
    with ``IPOPT_TUNED``, its best configuration found;
  * ``nlpsol ipopt, cold``: the refiner's own NLP through ``nlpsol("ipopt")`` with ipopt's
    defaults, cold (no warm start), same initial guess; and with ``IPOPT_TUNED`` (``tol``
    1e-6, ``acceptable_tol`` 1e-4), the fastest ipopt options found for these problems.

Prints p50/p95/max wall time (ms), the share of ``optimal`` answers (for the baselines:
ipopt's success that also passes the refiner's independent clearance check; a start whose
tool touches a wall is infeasible for every variant, as the refiner answers it, without a
solve) and the ratios baseline / ours, like against like (cold baselines against the refiner
cold, the warm "before" against the refiner warm), also as the median of per-problem ratios.
Variants run interleaved problem by problem, so a change of load hits all alike. The machine
is shared: compare the ratios of one run, not absolute times.
Run: ``.venv/bin/python benchmarks/bench_mpc.py [--problems FILE] [--limit N]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

import casadi as ca
import numpy as np

from planner.mpc import MPCRefiner, MPCSettings
from planner.mpc.clearance import (
    MIN_START_CLEARANCE_M,
    choose_start_heading,
    meets_profile,
    stage_radii,
    stage_requirements,
)
from planner.mpc.distance import min_clearance
from planner.mpc.problem import (
    G_SCALE_M,
    NU,
    NX,
    SOFT_MIN_M,
    MPCProblem,
    soft_min,
    step,
    wall_margins,
)
from planner.mpc.record import (
    RecordedProblem,
    current_solver,
    load_problems,
    replay_kwargs,
    sequences,
)
from planner.mpc.reference import (
    cold_guess,
    dedupe_path,
    reference_speed,
    reference_states,
)

DEFAULT_PROBLEMS = Path(__file__).resolve().parents[1] / "tests/planner/data/mpc_problems.jsonl"
CHECK_TOL_M = 1e-6


@dataclasses.dataclass
class Prepared:
    """One recorded problem with what the baselines need (the refiner's cold inputs)."""

    rec: RecordedProblem
    x0: np.ndarray
    u_prev: np.ndarray
    ref: np.ndarray
    r_tip: np.ndarray
    r_end: np.ndarray
    required: np.ndarray
    guess_states: np.ndarray
    guess_controls: np.ndarray


_PROBLEMS: dict[MPCSettings, MPCProblem] = {}


def _problem(s: MPCSettings) -> MPCProblem:
    """The refiner's NLP for ``s`` (two wall slots), built once."""
    if s not in _PROBLEMS:
        _PROBLEMS[s] = MPCRefiner(s).problem
    return _PROBLEMS[s]


def prepare(rec: RecordedProblem) -> Prepared:
    """The cold problem data as the refiner builds it (the free start heading chosen as the
    refiner chooses it)."""
    s = rec.settings
    path = dedupe_path(rec.waypoints)
    c = s.clearance_m if rec.clearance_m is None else rec.clearance_m
    x0 = rec.start
    if rec.free_heading:
        x0 = choose_start_heading(x0, rec.walls, s.tool_length_m, c)
    if path.shape[0] == 1:
        path = np.vstack([x0[:2], path])
    d0 = min_clearance(x0[None], rec.walls, s.tool_length_m)
    speed = reference_speed(path, x0, s)
    ref = reference_states(path, x0, s.horizon, s.dt_s, speed, rec.reference)
    r_tip, r_end = stage_radii(_problem(s), d0, c)
    st, co = cold_guess(x0, path, s, speed, rec.walls, float(np.max(r_end)))
    req = stage_requirements(d0, c, s.horizon)
    return Prepared(rec, x0, rec.u_prev, ref, r_tip, r_end, req, st, co)


class OptiBaseline:
    """The refiner's NLP as a ``casadi.Opti`` problem, built once, solved cold (expand=True)."""

    def __init__(self, s: MPCSettings, n_walls: int, extra: dict | None = None) -> None:
        H = s.horizon
        opti = ca.Opti()
        X = opti.variable(NX, H + 1)
        U = opti.variable(NU, H)
        self.x0, self.u_prev = opti.parameter(NX), opti.parameter(NU)
        self.ref = opti.parameter(NX, H)
        self.walls = opti.parameter(4, n_walls)
        self.r_tip, self.r_end = opti.parameter(H), opti.parameter(H)
        cost = 0
        u_last = self.u_prev
        for k in range(H):
            w = s.q_terminal if k == H - 1 else 1.0
            cost += w * s.q_pos * ca.sumsqr(X[0:2, k + 1] - self.ref[0:2, k])
            cost += w * s.q_theta * (2 * ca.sin((X[2, k + 1] - self.ref[2, k]) / 2)) ** 2
            cost += s.r_v * U[0, k] ** 2 + s.r_omega * U[1, k] ** 2
            du = U[:, k] - u_last
            cost += s.r_dv * du[0] ** 2 + s.r_domega * du[1] ** 2
            u_last = U[:, k]
        opti.minimize(cost)
        opti.subject_to(X[:, 0] == self.x0)
        for k in range(H):
            opti.subject_to(X[:, k + 1] == step(X[:, k], U[:, k], s.dt_s))
            for j in range(n_walls):
                m = wall_margins(X[:, k + 1], self.walls[:, j], self.r_tip[k], self.r_end[k], s)
                if s.merge_wall_rows:
                    opti.subject_to(soft_min(m, SOFT_MIN_M / G_SCALE_M) >= 0)
                else:
                    opti.subject_to(ca.vertcat(*m) >= 0)
        opti.subject_to(opti.bounded(s.v_min_mps, U[0, :], s.v_max_mps))
        opti.subject_to(opti.bounded(-s.omega_max_rps, U[1, :], s.omega_max_rps))
        ipopt = {"print_level": 0, "sb": "yes", **(extra or {})}
        opti.solver("ipopt", {"expand": True, "print_time": False}, ipopt)
        self.opti, self.X, self.U = opti, X, U

    def solve(self, p: Prepared) -> tuple[bool, np.ndarray]:
        o = self.opti
        o.set_value(self.x0, p.x0)
        o.set_value(self.u_prev, p.u_prev)
        o.set_value(self.ref, p.ref.T)
        o.set_value(self.walls, p.rec.walls.reshape(-1, 4).T)
        o.set_value(self.r_tip, p.r_tip)
        o.set_value(self.r_end, p.r_end)
        o.set_initial(self.X, p.guess_states.T)
        o.set_initial(self.U, p.guess_controls.T)
        try:
            sol = o.solve()
            return True, np.array(sol.value(self.X)).T
        except RuntimeError:
            return False, p.guess_states


IPOPT_TUNED = {"tol": 1e-6, "acceptable_tol": 1e-4}
"""ipopt's best options found for these problems (of defaults, ``mu_strategy`` adaptive and
these tolerances, first 80 problems: p50 139 / 143 / 125 ms, the same share solved); given
to both tuned baselines (Opti's ipopt options, and nlpsol's as ``ipopt.*``)."""


class NlpsolBaseline:
    """The refiner's own NLP through ``nlpsol("ipopt")``, cold: ipopt's defaults, or with
    ``extra`` options."""

    def __init__(self, problem: MPCProblem, extra: dict | None = None) -> None:
        self.problem = problem
        tuned = {f"ipopt.{k}": v for k, v in (extra or {}).items()}
        opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", **tuned}
        self.solver = ca.nlpsol("bench_ipopt", "ipopt", problem.nlp, opts)

    def solve(self, p: Prepared) -> tuple[bool, np.ndarray]:
        prob = self.problem
        lbw, ubw = prob.bounds(p.x0, p.u_prev)
        sol = self.solver(
            x0=prob.pack(p.guess_states, p.guess_controls, p.u_prev),
            p=prob.pack_params(p.ref, p.rec.walls, p.r_tip, p.r_end),
            lbx=lbw,
            ubx=ubw,
            lbg=prob.lbg,
            ubg=prob.ubg,
        )
        ok = bool(self.solver.stats()["success"])
        return ok, prob.unpack(np.array(sol["x"]).reshape(-1))[0]


def percentiles(times: list[float]) -> tuple[float, float, float]:
    t = np.array(times) * 1e3
    return float(np.percentile(t, 50)), float(np.percentile(t, 95)), float(t.max())


class RefinerVariant:
    """``MPCRefiner`` with setting overrides: one refiner per sequence (episode), calls in
    their order; ``warm=False`` drops the warm start before every call."""

    def __init__(self, warm: bool, **overrides: object) -> None:
        self.warm, self.overrides = warm, overrides
        self.refiner: MPCRefiner | None = None
        self.warm_starts = 0  # calls that started from a shifted solution, all sequences

    def new_sequence(self, rec: RecordedProblem) -> None:
        if self.refiner is not None:
            self.warm_starts += self.refiner.warm_starts
        s = dataclasses.replace(current_solver(rec.settings), **self.overrides)  # type: ignore[arg-type]
        self.refiner = MPCRefiner(s)
        self.refiner.warm_up(rec.walls.shape[0])

    def solve(self, p: Prepared) -> tuple[float, bool]:
        assert self.refiner is not None
        if not self.warm:
            self.refiner.reset()
        t = time.perf_counter()
        out = self.refiner.refine(**replay_kwargs(p.rec))
        return time.perf_counter() - t, out.status == "optimal"


class BaselineVariant:
    """A cold baseline (``"opti"`` or ``"nlpsol"``), built once per settings and wall count;
    optimal = the solver's success and the refiner's independent clearance check."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.built: dict[tuple, OptiBaseline | NlpsolBaseline] = {}

    def new_sequence(self, rec: RecordedProblem) -> None:
        pass

    def solve(self, p: Prepared) -> tuple[float, bool]:
        s = p.rec.settings
        key = (s, p.rec.walls.shape[0])
        if key not in self.built:
            if self.name.startswith("opti"):
                extra = IPOPT_TUNED if self.name == "opti-tuned" else None
                self.built[key] = OptiBaseline(s, p.rec.walls.shape[0], extra)
            else:
                extra = IPOPT_TUNED if self.name == "nlpsol-tuned" else None
                self.built[key] = NlpsolBaseline(MPCRefiner(s).problem, extra)
        t = time.perf_counter()
        if min_clearance(p.x0[None], p.rec.walls, s.tool_length_m) < MIN_START_CLEARANCE_M:
            # the refiner's own rule, applied alike: a start touching a wall has no safe
            # refinement (ipopt "solved" 5 of the fixture's 17 by leaving the wall, which the
            # clearance profile's zero floor for the first states let through)
            return time.perf_counter() - t, False
        success, states = self.built[key].solve(p)
        took = time.perf_counter() - t
        clear = meets_profile(states, p.rec.walls, s.tool_length_m, p.required, CHECK_TOL_M)
        return took, bool(success and clear)


def run_interleaved(
    problems: list[RecordedProblem], variants: dict[str, RefinerVariant | BaselineVariant]
) -> dict[str, tuple[np.ndarray, float]]:
    """Every variant on every problem, interleaved problem by problem (so a change of the
    machine's load hits all variants alike): label -> (seconds per problem, optimal share)."""
    times: dict[str, list[float]] = {k: [] for k in variants}
    ok = dict.fromkeys(variants, 0)
    for seq in sequences(problems):
        for v in variants.values():
            v.new_sequence(seq[0])
        for rec in seq:
            p = prepare(rec)
            for label, v in variants.items():
                took, good = v.solve(p)
                times[label].append(took)
                ok[label] += good
    return {k: (np.array(times[k]), ok[k] / len(problems)) for k in variants}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=Path, default=DEFAULT_PROBLEMS)
    ap.add_argument("--limit", type=int, default=0, help="first N problems only (0: all)")
    args = ap.parse_args()
    problems = load_problems(args.problems)
    if args.limit:
        problems = problems[: args.limit]
    warm, cold = "refiner, warm (as in the loop)", "refiner, cold"
    variants: dict[str, RefinerVariant | BaselineVariant] = {
        warm: RefinerVariant(warm=True),
        cold: RefinerVariant(warm=False),
        "before: qrqp + Gauss-Newton, warm": RefinerVariant(
            warm=True, qpsol="qrqp", hessian="gauss-newton", tol_du=1e-4
        ),
        "Opti + ipopt, expand=True, cold": BaselineVariant("opti"),
        "Opti + ipopt tol 1e-6, cold": BaselineVariant("opti-tuned"),
        "nlpsol ipopt, cold": BaselineVariant("nlpsol"),
        "nlpsol ipopt tol 1e-6, cold": BaselineVariant("nlpsol-tuned"),
    }
    load0 = os.getloadavg()[0]
    results = run_interleaved(problems, variants)
    refiner_warm = variants[warm]
    assert isinstance(refiner_warm, RefinerVariant) and refiner_warm.refiner is not None
    used = refiner_warm.warm_starts + refiner_warm.refiner.warm_starts
    print(f"{len(problems)} recorded MPC problems from {args.problems.name}, variants interleaved")
    print(f"{'variant':34s} {'p50 ms':>8s} {'p95 ms':>8s} {'max ms':>8s} {'optimal':>8s}")
    stats = {}
    for label, (times, share) in results.items():
        stats[label] = percentiles(list(times))
        p50, p95, mx = stats[label]
        print(f"{label:34s} {p50:8.1f} {p95:8.1f} {mx:8.1f} {share * 100:7.1f}%")
    # like against like: a warm baseline against the refiner warm, a cold one against it cold
    for label in list(results)[2:]:
        mine = warm if label.endswith("warm") else cold
        ratios = " / ".join(f"{b / o:.1f}x" for b, o in zip(stats[label], stats[mine], strict=True))
        paired = float(np.median(results[label][0] / results[mine][0]))
        print(f"{label} / {mine} (p50 / p95 / max): {ratios}; per-problem median {paired:.1f}x")
    print(
        f"warm starts the loop could use (start on the last solution): {used} of "
        f"{len(problems)} calls"
    )
    print("targets: in-loop p95 <= 20 ms, max <= 100 ms, >= 95 % optimal, >= 10x a fair cold Opti")
    load1 = os.getloadavg()[0]
    print(
        f"machine load average {load0:.1f} at the start, {load1:.1f} at the end, "
        f"{os.cpu_count()} cores"
    )


if __name__ == "__main__":
    main()
