"""MPC refinement of a waypoint path: the paper's micro-scale shape manipulation.

The tooltip follows the action tree's waypoints as a unicycle while the tooltip and both ends
of the T-tool's crossbar keep ``clearance`` from the walls (smooth constraints). The NLP is
built once per ``MPCRefiner`` (``planner.mpc.problem``) and solved many times with warm starts
(``planner.mpc.solver`` holds the solver comparison). Every answer is verified by an independent
dense geometric check (``planner.mpc.reference.min_clearance``): a trajectory that violates the
clearance is never reported ``optimal``; when the solver fails, the unrefined path is returned
as a marked fallback.

Usage::

    refiner = MPCRefiner(MPCSettings())
    out = refiner.refine(waypoints, start=[x, y, theta], walls=workspace.walls)
    if out.status == "optimal": ...
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from planner.errors import InvalidInput
from planner.geometry import as_points
from planner.mpc.codegen import build_codegen_solver
from planner.mpc.problem import MPCProblem, build_problem, tightened_radii
from planner.mpc.reference import (
    dedupe_path,
    fallback_states,
    hold_before_walls,
    initial_guess,
    min_clearance,
    reference_speed,
    reference_states,
)
from planner.mpc.settings import MPCSettings, RefinedTrajectory
from planner.mpc.solver import DeadlineCallback, build_solver, solver_succeeded
from planner.mpc.warm import WarmStart, same_pose, shift_constraint_duals, shifted_start

__all__ = ["MPCRefiner", "check_walls"]

_log = logging.getLogger(__name__)
CHECK_TOL_M = 1e-6  # numerical slack of the verification (the tests allow 1e-4)
REFERENCES = ("segment", "path")


BUILD_LOCK = threading.Lock()
"""Serialises building CasADi expressions and solvers across all refiners of the process:
CasADi's graph construction is not thread-safe (two service worker threads warming up their
refiners at once aborted the process). Solving with separate solver objects stays parallel."""


def check_walls(walls: object, max_walls: int) -> np.ndarray:
    """Validate wall segments: (k, 2, 2) finite, k <= max_walls, each of positive length.

    Raises:
        InvalidInput: on a bad shape, NaN/inf, too many walls or a zero-length wall.
    """
    try:
        arr = np.array(walls, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"walls must be numeric (k, 2, 2) segments: {exc}") from None
    if arr.size == 0:
        return np.zeros((0, 2, 2))
    if arr.ndim != 3 or arr.shape[1:] != (2, 2):
        raise InvalidInput(f"walls must have shape (k, 2, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput("walls hold NaN or inf")
    if arr.shape[0] > max_walls:
        raise InvalidInput(f"at most {max_walls} walls (MPCSettings.max_walls), got {arr.shape[0]}")
    lengths = np.linalg.norm(arr[:, 1] - arr[:, 0], axis=1)
    if np.any(lengths < 1e-6):
        raise InvalidInput(f"every wall needs a length >= 1e-6 m, got lengths {lengths.tolist()}")
    return arr


def _check_start(start: object) -> np.ndarray:
    try:
        arr = np.array(start, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"start must be [x, y, theta]: {exc}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InvalidInput(f"start must be 3 finite numbers [x, y, theta], got {start!r}")
    return arr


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
    """

    def __init__(self, settings: MPCSettings | None = None) -> None:
        self.settings = settings if settings is not None else MPCSettings()
        self._built: dict[int, _Built] = {}
        self._warm: WarmStart | None = None
        self._lock = threading.Lock()
        self._guess_radius = self.settings.clearance_m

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
    ) -> RefinedTrajectory:
        """Refine ``waypoints`` into H steps of tooltip motion that keep clear of ``walls``.

        Args:
            waypoints: (m, 2) tooltip waypoints, metres, table frame (m >= 1; a single point is
                approached straight from the start).
            start: [x, y, theta] start pose of the tooltip (theta: direction of travel).
            walls: (k, 2, 2) wall segments (e.g. ``Workspace.walls``), k <= ``max_walls``.
            clearance_m: minimum distance of the tool (tooltip, crossbar ends, and the crossbar
                at every state) to every wall; ``settings.clearance_m`` when None. A start
                closer than this to a wall cannot give ``optimal`` (the check includes it).
            reference: ``"segment"`` (constant reference per segment, the paper's) or
                ``"path"`` (time-indexed reference moving along the path at v_nominal).
            u_prev: [v, omega] applied before the horizon (for the input-rate cost).

        Returns:
            RefinedTrajectory; ``status`` is ``optimal`` only when the solver converged and
            the independent dense clearance check passed.

        Raises:
            InvalidInput: NaN/inf, wrong shapes, too many or zero-length walls, a negative
                clearance, an unknown reference mode, or all waypoints at the start.
        """
        s = self.settings
        pts = as_points(waypoints, "waypoints", min_points=1)
        x0 = _check_start(start)
        wl = check_walls(walls, s.max_walls)
        try:
            c = float(s.clearance_m if clearance_m is None else clearance_m)
        except (TypeError, ValueError):
            raise InvalidInput(f"clearance_m must be a number, got {clearance_m!r}") from None
        if not (math.isfinite(c) and c >= 0):
            raise InvalidInput(f"clearance_m must be a finite number >= 0, got {c!r}")
        if reference not in REFERENCES:
            raise InvalidInput(f"reference must be one of {REFERENCES}, got {reference!r}")
        up = np.array(u_prev, dtype=float).reshape(-1)
        if up.shape != (2,) or not np.all(np.isfinite(up)):
            raise InvalidInput(f"u_prev must be 2 finite numbers [v, omega], got {u_prev!r}")
        path = dedupe_path(pts)
        if path.shape[0] == 1:
            if np.linalg.norm(path[0] - x0[:2]) < 1e-9:
                raise InvalidInput("waypoints coincide with the start: nothing to refine")
            path = np.vstack([x0[:2], path])
        with self._lock:
            built = self._get(self.wall_slots(wl.shape[0]))
            r_tip, r_end = tightened_radii(s, float(c))
            self._guess_radius = float(max(r_tip, r_end))
            return self._refine_locked(
                built, path, x0, wl, float(c), reference, up, time.monotonic()
            )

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
        walls: np.ndarray,
        clearance: float,
        mode: str,
        u_prev: np.ndarray,
        t0: float,
    ) -> RefinedTrajectory:
        s = self.settings
        prob = built.problem
        H = s.horizon
        speed = reference_speed(path, x0, s)
        ref = reference_states(path, x0, H, s.dt_s, speed, mode)
        params = prob.pack_params(x0, u_prev, ref, walls, clearance)
        warm_from = self._warm.solver if self._warm is not None else ""
        w0, lam_g0, lam_x0 = self._start_point(prob, path, x0, walls, speed)
        deadline = t0 + s.deadline_s
        names = self._solver_names()
        timed_out = False
        iterations = 0
        for attempt, name in enumerate(names):
            if time.monotonic() >= deadline:
                timed_out = True
                break
            solver = built.solvers[name]
            built.callback.arm(deadline)
            kwargs: dict[str, Any] = {
                "x0": w0,
                "p": params,
                "lbx": prob.lbw,
                "ubx": prob.ubw,
                "lbg": prob.lbg,
                "ubg": prob.ubg,
            }
            if lam_g0 is not None and lam_x0 is not None and attempt == 0 and warm_from == name:
                kwargs["lam_g0"] = lam_g0
                kwargs["lam_x0"] = lam_x0
            sol = solver(**kwargs)
            stats = solver.stats()
            iterations = int(stats.get("iter_count", 0))
            if built.callback.stopped or time.monotonic() > deadline:
                timed_out = True
                break
            if not solver_succeeded(name, stats):
                _log.debug("MPC %s failed: %s", name, stats.get("return_status"))
                continue
            w = np.array(sol["x"]).reshape(-1)
            states, controls = prob.unpack(w)
            clear = min_clearance(states, walls, s.tool_length_m)
            if clear < clearance - CHECK_TOL_M:
                _log.info("MPC %s converged but clearance %.5f < %.5f", name, clear, clearance)
                continue
            self._warm = WarmStart(
                w=w,
                lam_g=np.array(sol["lam_g"]).reshape(-1),
                lam_x=np.array(sol["lam_x"]).reshape(-1),
                states=states,
                walls=walls.copy(),
                solver=name,
            )
            return RefinedTrajectory(
                states=states,
                controls=controls,
                status="optimal",
                min_clearance=clear,
                solve_time_s=time.monotonic() - t0,
                fallback=False,
                solver=name,
                iterations=iterations,
            )
        self._warm = None
        states = fallback_states(path, x0, H)
        return RefinedTrajectory(
            states=states,
            controls=np.zeros((H, 2)),
            status="timeout" if timed_out else "infeasible",
            min_clearance=min_clearance(states, walls, s.tool_length_m),
            solve_time_s=time.monotonic() - t0,
            fallback=True,
            iterations=iterations,
        )

    def _start_point(
        self, prob: MPCProblem, path: np.ndarray, x0: np.ndarray, walls: np.ndarray, speed: float
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Initial primal (and dual) guess: the shifted last solution when this call
        continues it (start at its second state, same walls), its unshifted copy when the
        start is the same, else a guess that follows the path."""
        s = self.settings
        warm = self._warm
        if warm is not None and warm.walls.shape == walls.shape and np.allclose(warm.walls, walls):
            for shift in (1, 0):
                if same_pose(warm.states[shift], x0):
                    return shifted_start(prob, warm, shift)
        states, controls = initial_guess(
            x0,
            path,
            s.horizon,
            s.dt_s,
            speed,
            (s.v_min_mps, s.v_max_mps),
            s.omega_max_rps,
        )
        states, controls = hold_before_walls(
            states, controls, walls, s.tool_length_m, self._guess_radius
        )
        return prob.pack(states, controls), None, None
