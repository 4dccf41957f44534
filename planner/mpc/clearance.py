"""What clearance each state of a refined trajectory must keep, and which wall rows can matter.

Two things the refiner decides per call, before solving (numpy only):

* **The clearance profile.** A tool that starts closer to a wall than the requested clearance
  (the loop refines from the tool's measured pose, e.g. just after a push through the gate)
  cannot meet it at once: asking for it at state 1 made such problems infeasible. The
  requirement then starts at the start's own clearance ``d0`` and reaches the requested one
  after ``RAMP_STAGES`` states: the trajectory never goes closer to a wall than the tool
  already is, and is fully clear from state ``RAMP_STAGES`` on. The NLP's radii ramp the same
  way; the independent check (:func:`meets_profile`) verifies the states and the straight
  pieces between them against the profile. A start that touches or crosses a wall
  (``d0 < MIN_START_CLEARANCE_M``) has no safe refinement at all.
* **Rows that cannot be active.** The tooltip moves at most ``dt v_max`` per step, so at
  state k every point of the tool lies within ``k dt v_max + L/2`` of the start tooltip. A
  wall farther from the start tooltip than that plus the stage's radius satisfies all of its
  five constraint rows at state k for every trajectory the dynamics allow; those rows get a
  lower bound of -inf (dropped from the QPs, the optimum unchanged). Far from the gate this
  drops most rows of the first stages.
"""

from __future__ import annotations

import numpy as np

from planner.geometry import point_segment_distance
from planner.mpc.distance import clearance_tracks, min_clearance
from planner.mpc.problem import NZ, MPCProblem, tightened_radii
from planner.mpc.settings import MPCSettings

RAMP_STAGES = 10
"""States over which the clearance requirement rises from the start's own to the requested."""

MIN_START_CLEARANCE_M = 5e-4
"""A start closer than this to a wall (the tool touching it) has no safe refinement."""

START_MARGIN_M = 1e-4
"""The profile starts this much below the start's own clearance (numerical slack)."""


def stage_requirements(start_clearance: float, clearance: float, horizon: int) -> np.ndarray:
    """Clearance (m) required of states 0..H: (H+1,).

    ``clearance`` everywhere when the start keeps it; otherwise the start's own clearance
    (less ``START_MARGIN_M``) up to state ``RAMP_STAGES - 1`` and ``clearance`` from there.
    """
    req = np.full(horizon + 1, float(clearance))
    if start_clearance < clearance:
        floor = max(start_clearance - START_MARGIN_M, 0.0)
        req[: min(RAMP_STAGES, horizon + 1)] = floor
    return req


def stage_radii(
    problem: MPCProblem, start_clearance: float, clearance: float
) -> tuple[np.ndarray, np.ndarray]:
    """Radii (tooltip, crossbar end), each (H,), that the NLP asks of states 1..H.

    The requested clearance's tightened radii, ramped linearly from the start's own
    clearance over ``RAMP_STAGES`` states when the start is closer than requested.
    """
    s = problem.settings
    H = s.horizon
    r_tip, r_end = (float(r) for r in tightened_radii(s, clearance))
    tip, end = np.full(H, r_tip), np.full(H, r_end)
    if start_clearance < clearance:
        d0 = max(start_clearance - START_MARGIN_M, 0.0)
        k = np.arange(1, H + 1)
        frac = np.minimum(k / RAMP_STAGES, 1.0)
        tip = np.minimum(r_tip, d0 + (r_tip - d0) * frac)
        end = np.minimum(r_end, d0 + (r_end - d0) * frac)
    return tip, end


def meets_profile(
    states: np.ndarray, walls: np.ndarray, tool_length_m: float, required: np.ndarray, tol: float
) -> bool:
    """Independent check: every state (tooltip, crossbar ends, the whole crossbar) keeps
    ``required[k]`` and every straight piece k -> k+1 of the three tool points keeps
    ``min(required[k], required[k + 1])``, within ``tol`` (m)."""
    if walls.shape[0] == 0:
        return True
    return profile_holds(*clearance_tracks(states, walls, tool_length_m), required, tol)


def profile_holds(
    per_state: np.ndarray, per_piece: np.ndarray, required: np.ndarray, tol: float
) -> bool:
    """:func:`meets_profile` on tracks already measured by
    ``planner.mpc.distance.clearance_tracks``."""
    piece_req = np.minimum(required[:-1], required[1:])
    return bool(np.all(per_state >= required - tol) and np.all(per_piece >= piece_req - tol))


def inactive_rows(
    problem: MPCProblem, start: np.ndarray, walls: np.ndarray, r_end: np.ndarray
) -> np.ndarray:
    """Boolean mask (n_g,) of wall rows no dynamically feasible trajectory can violate.

    Args:
        problem: the built NLP (row layout: stage 0 dynamics; stages 1..H-1 dynamics then
            ``n_path`` wall rows, the same number per wall slot; stage H wall rows).
        start: (3,) start pose.
        walls: (k, 2, 2) the call's walls (slots beyond k are switched off anyway).
        r_end: (H,) the crossbar-end radius of states 1..H (the larger of the two radii).
    """
    s = problem.settings
    H = s.horizon
    mask = np.zeros(problem.n_g, dtype=bool)
    if walls.shape[0] == 0:
        return mask
    reach = s.dt_s * max(abs(s.v_min_mps), s.v_max_mps) * np.arange(1, H + 1)
    reach += s.tool_length_m / 2
    per_wall = problem.n_path // s.max_walls
    for j, (a, b) in enumerate(walls):
        d = float(point_segment_distance(start[None, :2], a, b)[0])
        far = d > reach + r_end + 1e-3  # (H,) stages 1..H where wall j cannot matter
        for k in np.flatnonzero(far) + 1:
            row = NZ + (k - 1) * problem.g_per_stage + (NZ if k < H else 0)
            row += j * per_wall
            mask[row : row + per_wall] = True
    return mask


def reachable_walls(
    settings: MPCSettings, start: np.ndarray, walls: np.ndarray, clearance: float
) -> np.ndarray:
    """Boolean mask (k,) of the walls some dynamically feasible trajectory can come near.

    The bound of :func:`inactive_rows` at the last stage, with the full (untightened-ramp)
    crossbar-end radius: a wall farther from the start's tooltip than the tool can travel in
    H steps plus half the crossbar plus that radius cannot constrain any state, so the NLP
    need not carry it (a request naming many far walls would otherwise build a problem with
    a slot for each: 64 slots took 46 s to build).
    """
    if walls.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    s = settings
    reach = s.dt_s * max(abs(s.v_min_mps), s.v_max_mps) * s.horizon + s.tool_length_m / 2
    r = max(float(x) for x in tightened_radii(s, clearance))
    d = np.array([float(point_segment_distance(start[None, :2], a, b)[0]) for a, b in walls])
    return np.asarray(d <= reach + r + 1e-3, dtype=bool)


HEADING_SAMPLES = 72
"""Headings tried (every 5 degrees) when the start heading is free."""


def choose_start_heading(
    start: np.ndarray, walls: np.ndarray, tool_length_m: float, clearance: float
) -> np.ndarray:
    """The start pose with the heading nearest ``start[2]`` whose tool keeps ``clearance``
    from every wall (the given heading when it does; the one of most clearance when none
    does). For a tool that touches down at the start (it is lifted, so its yaw is free)."""
    if walls.shape[0] == 0 or min_clearance(start[None], walls, tool_length_m) >= clearance:
        return start.copy()
    offsets = np.arange(HEADING_SAMPLES) * (2 * np.pi / HEADING_SAMPLES)
    offsets = np.where(offsets > np.pi, offsets - 2 * np.pi, offsets)
    order = np.argsort(np.abs(offsets), kind="stable")
    best, best_d = start.copy(), -np.inf
    for off in offsets[order]:
        pose = np.array([start[0], start[1], start[2] + off])
        d = min_clearance(pose[None], walls, tool_length_m)
        if d >= clearance:
            return pose
        if d > best_d:
            best, best_d = pose, d
    return best
