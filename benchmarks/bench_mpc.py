"""MPC speed: warm receding-horizon solves of MPCRefiner vs a cold casadi.Opti + ipopt solve.

H = 50 with the two gate walls of the default cell, tooltip and both crossbar ends constrained.
The tool follows a push path through the gate, one receding-horizon step after another (start
= the previous plan's second state, warm start with shifted primal and dual variables).

Baselines, same problem (same cost, model, smooth wall constraints, built from the same
``planner.mpc.problem`` helpers), same run, same scenario states:
  * ``Opti built per call``: ``casadi.Opti`` problem built and solved cold with ipopt on every
    call (the issue's baseline);
  * ``Opti cold solve``: the Opti problem built once, each call solved cold (no warm start).

Prints medians (ms) and ratios; targets: warm median <= 5 ms and >= 10x faster than the
per-call Opti baseline. Run: ``.venv/bin/python benchmarks/bench_mpc.py [--steps N]``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import casadi as ca
import numpy as np

from planner.mpc import MPCRefiner, MPCSettings
from planner.mpc.problem import smooth_wall_distance_sq, step, tightened_radii
from planner.mpc.reference import reference_states
from planner.workspace import default_workspace


def build_opti(s: MPCSettings, walls: np.ndarray, clearance: float):
    """The MPC as a casadi.Opti problem (parameters: start, u_prev, reference)."""
    opti = ca.Opti()
    H = s.horizon
    X = opti.variable(3, H + 1)
    U = opti.variable(2, H)
    x0 = opti.parameter(3)
    u_prev = opti.parameter(2)
    ref = opti.parameter(3, H)
    cost = 0
    u_last = u_prev
    for k in range(H):
        w = s.q_terminal if k == H - 1 else 1.0
        cost += w * s.q_pos * ca.sumsqr(X[0:2, k + 1] - ref[0:2, k])
        cost += w * s.q_theta * (2 * ca.sin((X[2, k + 1] - ref[2, k]) / 2)) ** 2
        cost += s.r_v * U[0, k] ** 2 + s.r_omega * U[1, k] ** 2
        du = U[:, k] - u_last
        cost += s.r_dv * du[0] ** 2 + s.r_domega * du[1] ** 2
        u_last = U[:, k]
    opti.minimize(cost)
    opti.subject_to(X[:, 0] == x0)
    r_tip, r_end = tightened_radii(s, clearance)
    half = s.tool_length_m / 2
    for k in range(H):
        opti.subject_to(X[:, k + 1] == step(X[:, k], U[:, k], s.dt_s))
        x = X[:, k + 1]
        n = ca.vertcat(-ca.sin(x[2]), ca.cos(x[2]))
        for wall in walls:
            wv = ca.DM(wall.reshape(-1))
            left, right = x[0:2] + half * n, x[0:2] - half * n
            for pt, r in ((x[0:2], r_tip), (left, r_end), (right, r_end)):
                d2 = smooth_wall_distance_sq(pt, wv, s.smoothing_m)
                opti.subject_to(ca.sqrt(d2 + 1e-10) >= r)
            bar = ca.vertcat(left, right)
            for end in (wv[0:2], wv[2:4]):  # wall ends kept off the crossbar
                d2 = smooth_wall_distance_sq(end, bar, s.smoothing_m)
                opti.subject_to(ca.sqrt(d2 + 1e-10) >= r_end)
    opti.subject_to(opti.bounded(s.v_min_mps, U[0, :], s.v_max_mps))
    opti.subject_to(opti.bounded(-s.omega_max_rps, U[1, :], s.omega_max_rps))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    return opti, X, U, x0, u_prev, ref


def opti_solve(handles, start, u_prev, ref_states, guess) -> bool:
    opti, X, U, x0, up, ref = handles
    opti.set_value(x0, start)
    opti.set_value(up, u_prev)
    opti.set_value(ref, ref_states.T)
    opti.set_initial(X, guess.T)
    opti.set_initial(U, 0)
    try:
        opti.solve()
        return True
    except RuntimeError:
        return False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30, help="receding-horizon steps")
    ap.add_argument("--baseline-calls", type=int, default=5, help="Opti per-call solves")
    args = ap.parse_args()
    ws = default_workspace()
    walls = ws.walls  # the two gate walls
    path = np.array([[-0.12, 0.09], [0.02, 0.04], [0.2, 0.0], [0.226, 0.0]])
    start = np.array([*path[0], math.atan2(path[1, 1] - path[0, 1], path[1, 0] - path[0, 0])])

    rows = []
    starts = []
    for solver in ("sqpmethod", "ipopt"):
        s = MPCSettings(solver=solver, fallback_solver=None, deadline_s=10.0)
        t = time.perf_counter()
        refiner = MPCRefiner(s)
        refiner.warm_up()
        build = time.perf_counter() - t
        out = refiner.refine(path, start, walls, reference="path")
        cold = out.solve_time_s
        times, cpu, ok, cur = [], [], 0, out
        for _ in range(args.steps):
            if solver == "sqpmethod":
                starts.append((cur.states[1].copy(), cur.controls[0].copy()))
            c0 = time.process_time()
            cur = refiner.refine(
                path, cur.states[1], walls, reference="path", u_prev=cur.controls[0]
            )
            cpu.append(time.process_time() - c0)
            times.append(cur.solve_time_s)
            ok += cur.status == "optimal"
        med_cpu = statistics.median(cpu)
        rows.append((solver, build, cold, statistics.median(times), max(times), ok, med_cpu))

    s = MPCSettings()
    handles = build_opti(s, walls, s.clearance_m)
    once, per_call, ok_once, ok_call = [], [], 0, 0
    for st_, up in starts[: args.baseline_calls * 2]:
        ref = reference_states(path, st_, s.horizon, s.dt_s, 0.9 * s.v_max_mps, "path")
        guess = np.vstack([st_, ref])
        t = time.perf_counter()
        ok_once += opti_solve(handles, st_, up, ref, guess)
        once.append(time.perf_counter() - t)
    for st_, up in starts[: args.baseline_calls]:
        ref = reference_states(path, st_, s.horizon, s.dt_s, 0.9 * s.v_max_mps, "path")
        t = time.perf_counter()
        ok_call += opti_solve(
            build_opti(s, walls, s.clearance_m), st_, up, ref, np.vstack([st_, ref])
        )
        per_call.append(time.perf_counter() - t)
    base_call = statistics.median(per_call)
    base_cold = statistics.median(once)

    print(f"MPC H={s.horizon}, dt={s.dt_s}s, {walls.shape[0]} gate walls, {args.steps} warm steps")
    print(
        f"{'variant':34s} {'build s':>8s} {'first ms':>9s} {'warm med ms':>12s} {'max ms':>8s} ok"
    )
    for solver, build, cold, med, mx, ok, _ in rows:
        print(
            f"{'MPCRefiner ' + solver:34s} {build:8.2f} {cold * 1e3:9.1f} {med * 1e3:12.2f} "
            f"{mx * 1e3:8.1f} {ok}/{args.steps}"
        )
    for label, med, ok, n in (
        ("Opti + ipopt, built once, cold", base_cold, ok_once, len(once)),
        ("Opti + ipopt, built per call", base_call, ok_call, len(per_call)),
    ):
        print(f"{label:34s} {'':18s} {med * 1e3:12.2f} {'':8s} {ok}/{n}")
    warm = rows[0][3]
    print(f"warm sqpmethod median: {warm * 1e3:.2f} ms wall (target <= 5 ms)")
    print(f"  same, process CPU time: {rows[0][6] * 1e3:.2f} ms (less sensitive to other jobs)")
    print(f"  machine load average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"ratio vs Opti built per call: {base_call / warm:.1f}x (target >= 10x)")
    print(f"ratio vs Opti cold solve (built once): {base_cold / warm:.1f}x")


if __name__ == "__main__":
    main()
