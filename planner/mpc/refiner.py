"""MPC refinement of a waypoint path: the paper's micro-scale shape manipulation.

The tooltip follows the action tree's waypoints as a unicycle while the tooltip and both ends
of the T-tool's crossbar keep ``clearance`` from the walls (smooth constraints). The NLP is
built once per ``MPCRefiner`` (``planner.mpc.problem``) and solved many times with warm starts
(``planner.mpc.solver`` holds the solver comparison). Every answer is verified by an independent
dense geometric check (``planner.mpc.clearance.meets_profile``): a trajectory that violates the
clearance is never reported ``optimal``; when the solver fails, the unrefined path is returned
as a marked fallback.

Usage::

    refiner = MPCRefiner(MPCSettings())
    out = refiner.refine(waypoints, start=[x, y, theta], walls=workspace.walls)
    if out.status == "optimal": ...
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from planner.errors import InvalidInput
from planner.geometry import as_points
from planner.mpc.clearance import (
    MIN_START_CLEARANCE_M,
    choose_start_heading,
    inactive_rows,
    profile_holds,
    reachable_walls,
    stage_radii,
    stage_requirements,
)
from planner.mpc.codegen import build_codegen_solver
from planner.mpc.distance import clearance_tracks, min_clearance
from planner.mpc.inputs import (
    check_clearance,
    check_reference,
    check_start,
    check_u_prev,
    check_walls,
)
from planner.mpc.problem import NZ, MPCProblem, build_problem
from planner.mpc.record import ProblemRecorder, RecordedProblem, recorder_from_env
from planner.mpc.reference import (
    cold_guess,
    dedupe_path,
    fallback_states,
    reference_speed,
    reference_states,
)
from planner.mpc.settings import MPCSettings, RefinedTrajectory
from planner.mpc.solver import DeadlineCallback, build_solver, solver_stats, solver_succeeded
from planner.mpc.warm import WarmStart, find_shift, shifted_start

__all__ = ["MPCRefiner", "check_walls"]

_log = logging.getLogger(__name__)
MAX_SHIFT = 25  # a warm start is shifted by at most this many stages (half the default H)
CHECK_TOL_M = 1e-6  # numerical slack of the verification (the tests allow 1e-4)

BUILD_LOCK = threading.Lock()
"""Serialises building CasADi expressions and solvers across all refiners of the process:
CasADi's graph construction is not thread-safe (two service worker threads warming up their
refiners at once aborted the process). Solving with separate solver objects stays parallel."""


@dataclass
class _Built:
    """One built problem size: the NLP, its deadline callback and its solvers by name."""

    problem: MPCProblem
    callback: DeadlineCallback
    solvers: dict[str, ca.Function]


class MPCRefiner:
    """Builds the MPC once and refines waypoint paths with it (thread-safe by a lock).

    Args:
        settings: the MPC settings; the problem and solvers are built lazily on first use
            (never at import), so constructing a refiner is cheap.
        recorder: appends every ``refine`` call to a JSONL file (``planner.mpc.record``);
            None: the one ``$SHEEPDOG_MPC_RECORD`` names, else no recording.
    """

    def __init__(
        self, settings: MPCSettings | None = None, recorder: ProblemRecorder | None = None
    ) -> None:
        self.settings = settings if settings is not None else MPCSettings()
        self.recorder = recorder if recorder is not None else recorder_from_env()
        self._sequence = self.recorder.new_sequence() if self.recorder is not None else ""
        self._calls = 0
        self.warm_starts = 0  # calls so far started from the last solution shifted
        self._built: dict[int, _Built] = {}
        self._warm: WarmStart | None = None
        self._lock = threading.Lock()

    def wall_slots(self, n_walls: int) -> int:
        """Wall slots of the problem used for ``n_walls`` walls: 2, 4, 8, ... up to
        ``max_walls`` (each size is built once, on first use; unused slots are switched off)."""
        slots = 2
        while slots < n_walls:
            slots *= 2
        return min(slots, self.settings.max_walls) if n_walls <= self.settings.max_walls else slots

    def _get(self, slots: int) -> _Built:
        with BUILD_LOCK:
            return self._build(slots)

    def _build(self, slots: int) -> _Built:
        if slots not in self._built:
            prob = build_problem(replace(self.settings, max_walls=slots))
            cb = DeadlineCallback(f"mpc_deadline_{slots}", prob.n_w, prob.n_g, prob.n_p)
            self._built[slots] = _Built(prob, cb, {})
        built = self._built[slots]
        for name in self._solver_names():
            if name not in built.solvers:
                if self.settings.codegen and name == "sqpmethod":
                    solver = build_codegen_solver(built.problem, built.callback)
                else:
                    solver = build_solver(name, built.problem, built.callback)
                built.solvers[name] = solver
        return built

    @property
    def problem(self) -> MPCProblem:
        """The NLP for the default cell's two walls (built on first access)."""
        with self._lock:
            return self._get(self.wall_slots(2)).problem

    def reset(self) -> None:
        """Forget the warm start (the next call starts from the path)."""
        with self._lock:
            self._warm = None

    def refine(
        self,
        waypoints: object,
        start: object,
        walls: object = (),
        clearance_m: float | None = None,
        reference: str = "segment",
        u_prev: object = (0.0, 0.0),
        free_heading: bool = False,
    ) -> RefinedTrajectory:
        """Refine ``waypoints`` into H steps of tooltip motion that keep clear of ``walls``.

        Args:
            waypoints: (m, 2) tooltip waypoints, metres, table frame (m >= 1; a single point is
                approached straight from the start).
            start: [x, y, theta] start pose of the tooltip (theta: direction of travel), e.g.
                the tool's measured pose; it need not point along the path.
            walls: (k, 2, 2) wall segments (e.g. ``Workspace.walls``), k <= ``max_walls``.
            clearance_m: minimum distance of the tool (tooltip, crossbar ends, and the crossbar
                at every state) to every wall; ``settings.clearance_m`` when None. A start
                closer than this is allowed: the trajectory then never goes closer to a wall
                than the start is and keeps the full clearance from state
                ``planner.mpc.clearance.RAMP_STAGES`` on. A start touching a wall (closer than
                ``MIN_START_CLEARANCE_M``) gives ``infeasible`` at once.
            reference: ``"segment"`` (constant reference per segment, the paper's) or
                ``"path"`` (time-indexed reference moving along the path at v_nominal).
            u_prev: [v, omega] applied before the horizon (for the input-rate cost).
            free_heading: the tool touches down at the start (it is lifted), so its yaw is
                free: when ``start[2]`` would put the tool within the clearance of a wall,
                the refinement starts from the nearest heading that keeps it
                (``planner.mpc.clearance.choose_start_heading``); ``states[0]`` says which.

        Returns:
            RefinedTrajectory; ``status`` is ``optimal`` only when the solver converged and
            the independent dense clearance check passed.

        Raises:
            InvalidInput: NaN/inf, wrong shapes, too many or zero-length walls, a negative
                clearance, an unknown reference mode, or all waypoints at the start.
        """
        s = self.settings
        pts = as_points(waypoints, "waypoints", min_points=1)
        x_in = check_start(start)
        wl = check_walls(walls, s.max_walls)
        c = check_clearance(clearance_m, s.clearance_m)
        mode = check_reference(reference)
        up = check_u_prev(u_prev)
        x0 = choose_start_heading(x_in, wl, s.tool_length_m, c) if free_heading else x_in
        path = dedupe_path(pts)
        if path.shape[0] == 1:
            if np.linalg.norm(path[0] - x0[:2]) < 1e-9:
                raise InvalidInput("waypoints coincide with the start: nothing to refine")
            path = np.vstack([x0[:2], path])
        active = wl[reachable_walls(s, x0, wl, c)]  # far walls need no slot in the NLP
        d0 = min_clearance(x0[None, :], wl, s.tool_length_m)  # the start's, measured once
        with self._lock:
            if d0 < MIN_START_CLEARANCE_M:
                # infeasible at once: answer before building a problem size for it
                _log.debug("MPC start touches a wall (clearance %.5f m)", d0)
                out = self._fallback(path, x0, wl, time.monotonic(), False, 0)
                self._record(pts, x_in, wl, clearance_m, c, mode, up, free_heading, out)
                return out
            built = self._get(self.wall_slots(active.shape[0]))
            t0 = time.monotonic()
            out = self._refine_locked(built, path, x0, d0, wl, active, c, mode, up, t0)
            self._record(pts, x_in, wl, clearance_m, c, mode, up, free_heading, out)
            return out

    def _record(
        self,
        pts: np.ndarray,
        x_in: np.ndarray,
        wl: np.ndarray,
        clearance_m: float | None,
        c: float,
        mode: str,
        up: np.ndarray,
        free_heading: bool,
        out: RefinedTrajectory,
    ) -> None:
        """Count the call and append it to the recorder (if any); call under the lock."""
        if self.recorder is not None:
            self.recorder.write(
                RecordedProblem(
                    waypoints=pts,
                    start=x_in,
                    walls=wl,
                    clearance_m=None if clearance_m is None else c,
                    reference=mode,
                    u_prev=up,
                    free_heading=bool(free_heading),
                    settings=self.settings,
                    sequence=self._sequence,
                    index=self._calls,
                    status=out.status,
                    solve_time_s=out.solve_time_s,
                    iterations=out.iterations,
                )
            )
        self._calls += 1

    def warm_up(self, n_walls: int = 2) -> None:
        """Build the problem and solvers for ``n_walls`` walls now (about 0.5-1 s) instead of
        on the first call."""
        with self._lock:
            self._get(self.wall_slots(n_walls))

    def _solver_names(self) -> list[str]:
        s = self.settings
        names = [s.solver]
        if s.fallback_solver is not None and s.fallback_solver != s.solver:
            names.append(s.fallback_solver)
        return names

    def _refine_locked(
        self,
        built: _Built,
        path: np.ndarray,
        x0: np.ndarray,
        d0: float,
        walls: np.ndarray,
        active: np.ndarray,
        clearance: float,
        mode: str,
        u_prev: np.ndarray,
        t0: float,
    ) -> RefinedTrajectory:
        """One solve from a start that does not touch a wall; ``d0``: the start's clearance
        (m, ``min_clearance`` of ``x0`` to ``walls``, at least ``MIN_START_CLEARANCE_M``);
        ``active``: the walls the NLP carries (``reachable_walls``), ``walls``: all of them
        (the independent verification and the reports)."""
        s = self.settings
        prob = built.problem
        H = s.horizon
        required = stage_requirements(d0, clearance, H)
        r_tip, r_end = stage_radii(prob, d0, clearance)
        speed = reference_speed(path, x0, s)
        ref = reference_states(path, x0, H, s.dt_s, speed, mode)
        params = prob.pack_params(ref, active, r_tip, r_end)
        lbw, ubw = prob.bounds(x0, u_prev)
        lbg = prob.lbg.copy()
        lbg[inactive_rows(prob, x0, active, np.maximum(r_tip, r_end))] = -np.inf
        warm_from = self._warm.solver if self._warm is not None else ""
        w0, lam_g0, lam_x0 = self._start_point(prob, path, x0, u_prev, active, speed, r_end)
        deadline = t0 + s.deadline_s
        timed_out = False
        iterations = 0
        for attempt, name in enumerate(self._solver_names()):
            if time.monotonic() >= deadline:
                timed_out = True
                break
            solver = built.solvers[name]
            built.callback.arm(deadline)
            kwargs: dict[str, Any] = {
                "x0": w0,
                "p": params,
                "lbx": lbw,
                "ubx": ubw,
                "lbg": lbg,
                "ubg": prob.ubg,
            }
            if lam_g0 is not None and lam_x0 is not None and attempt == 0 and warm_from == name:
                kwargs["lam_g0"] = lam_g0
                kwargs["lam_x0"] = lam_x0
            sol = solver(**kwargs)
            stats = solver_stats(solver)
            iterations = int(stats.get("iter_count", 0))
            if built.callback.stopped or time.monotonic() > deadline:
                timed_out = True
                break
            if not solver_succeeded(name, stats):
                _log.debug("MPC %s failed: %s", name, stats.get("return_status"))
                continue
            w = np.array(sol["x"]).reshape(-1)
            states, controls = prob.unpack(w)
            tracks = clearance_tracks(states, walls, s.tool_length_m)
            if not profile_holds(*tracks, required, CHECK_TOL_M):
                _log.info("MPC %s converged but the clearance check failed", name)
                continue
            self._warm = WarmStart(
                w=w,
                lam_g=np.array(sol["lam_g"]).reshape(-1),
                lam_x=np.array(sol["lam_x"]).reshape(-1),
                states=states,
                walls=active.copy(),
                solver=name,
            )
            return RefinedTrajectory(
                states=states,
                controls=controls,
                status="optimal",
                min_clearance=float(
                    min(tracks[0].min(initial=np.inf), tracks[1].min(initial=np.inf))
                ),
                solve_time_s=time.monotonic() - t0,
                fallback=False,
                solver=name,
                iterations=iterations,
            )
        return self._fallback(path, x0, walls, t0, timed_out, iterations)

    def _fallback(
        self,
        path: np.ndarray,
        x0: np.ndarray,
        walls: np.ndarray,
        t0: float,
        timed_out: bool,
        iterations: int,
    ) -> RefinedTrajectory:
        """The marked fallback: the unrefined path resampled (and the warm start dropped)."""
        s = self.settings
        self._warm = None
        states = fallback_states(path, x0, s.horizon)
        return RefinedTrajectory(
            states=states,
            controls=np.zeros((s.horizon, 2)),
            status="timeout" if timed_out else "infeasible",
            min_clearance=min_clearance(states, walls, s.tool_length_m),
            solve_time_s=time.monotonic() - t0,
            fallback=True,
            iterations=iterations,
        )

    def _start_point(
        self,
        prob: MPCProblem,
        path: np.ndarray,
        x0: np.ndarray,
        u_prev: np.ndarray,
        walls: np.ndarray,
        speed: float,
        r_end: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Initial primal (and dual) guess: the last solution shifted so that its stage at
        this start comes first (same walls, up to ``MAX_SHIFT`` stages on), else a guess
        that follows the path from the start and holds before the walls."""
        s = self.settings
        warm = self._warm
        if warm is not None and warm.walls.shape == walls.shape and np.allclose(warm.walls, walls):
            shift = find_shift(warm.states, x0, MAX_SHIFT)
            if shift is not None:
                w, lam_g, lam_x = shifted_start(prob, warm, shift)
                lb, _ = prob.bounds(x0, u_prev)
                w[:NZ] = lb[:NZ]
                self.warm_starts += 1
                return w, lam_g, lam_x
        states, controls = cold_guess(x0, path, s, speed, walls, float(np.max(r_end)))
        return prob.pack(states, controls, u_prev), None, None
