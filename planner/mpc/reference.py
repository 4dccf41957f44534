"""References, initial guesses and the clearance check of the MPC (table frame, metres).

Kept free of CasADi: the clearance check here is plain numpy geometry, independent of the
smooth formulation the solver sees, so it can be used to verify (and downgrade) solver output.
"""

from __future__ import annotations

import math

import numpy as np

from planner.mpc.distance import points_to_walls, tool_points
from planner.mpc.settings import MPCSettings

PURSUIT_LEAD = 3
"""Steps ahead on the reference that the initial guess steers at."""


def dedupe_path(waypoints: np.ndarray, eps_m: float = 1e-9) -> np.ndarray:
    """Drop consecutive waypoints closer than ``eps_m`` (a new (m', 2) array)."""
    keep = [0]
    for i in range(1, waypoints.shape[0]):
        if np.linalg.norm(waypoints[i] - waypoints[keep[-1]]) > eps_m:
            keep.append(i)
    return waypoints[keep].copy()


def project_on_path(path: np.ndarray, point: np.ndarray) -> float:
    """Arc length (m) of the point of the polyline ``path`` (m, 2) nearest to ``point`` (2,)."""
    seg = np.diff(path, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    best_d, best_s = np.inf, 0.0
    for i in range(seg.shape[0]):
        t = float(np.clip(np.dot(point - path[i], seg[i]) / lengths[i] ** 2, 0.0, 1.0))
        d = float(np.linalg.norm(path[i] + t * seg[i] - point))
        if d < best_d - 1e-12:  # ties: the earlier point of the path
            best_d, best_s = d, cum[i] + t * lengths[i]
    return best_s


def reference_states(
    path: np.ndarray,
    start: np.ndarray,
    horizon: int,
    dt_s: float,
    speed_mps: float,
    mode: str,
) -> np.ndarray:
    """Reference states (horizon, 3) for k = 1..H along ``path`` (m >= 2 distinct points).

    Progress starts at the projection of the start onto the path and advances at
    ``speed_mps``. ``mode="path"``: the reference is the point at that arc length (a
    time-indexed reference). ``mode="segment"``: the reference is the end waypoint of the
    segment that point lies on (constant over a segment, the paper's constant reference; for a
    two-point path it is the end point throughout). The heading is the segment's direction.
    """
    seg = np.diff(path, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    s0 = project_on_path(path, start[:2])
    sk = np.minimum(s0 + speed_mps * dt_s * np.arange(1, horizon + 1), cum[-1])
    idx = np.clip(np.searchsorted(cum, sk, side="right") - 1, 0, seg.shape[0] - 1)
    heading = np.arctan2(seg[idx, 1], seg[idx, 0])
    if mode == "segment":
        pts = path[idx + 1]
    else:
        t = (sk - cum[idx]) / lengths[idx]
        pts = path[idx] + t[:, None] * seg[idx]
    return np.column_stack([pts, heading])


def reference_speed(path: np.ndarray, x0: np.ndarray, settings: MPCSettings) -> float:
    """Speed (m/s) of the reference along the path: ``v_nominal_mps``, raised (up to 90 % of
    ``v_max_mps``) so that the remaining path fits into 90 % of the horizon's duration. A path
    longer than that is covered in part; the receding-horizon caller continues it."""
    s = settings
    remaining = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    remaining -= project_on_path(path, x0[:2])
    needed = remaining / (0.9 * s.horizon * s.dt_s)
    return float(min(max(s.v_nominal_mps, needed), 0.9 * s.v_max_mps))


def initial_guess(
    start: np.ndarray,
    path: np.ndarray,
    horizon: int,
    dt_s: float,
    speed_mps: float,
    v_bounds: tuple[float, float],
    omega_max: float,
    straight_steps: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """States (H+1, 3) and controls (H, 2) of the unicycle pursuing the path from the start
    (after ``straight_steps`` steps straight ahead at the reference speed).

    A forward simulation of the model itself (midpoint heading), so the guess satisfies the
    dynamics and the input bounds exactly even when the start heading is far from the path's
    (the tool then turns on the spot before it moves): the tool steers at the reference point
    ``PURSUIT_LEAD`` steps ahead, at the reference speed, slowed by the cosine of its heading
    error.
    """
    ref = reference_states(path, start, horizon + PURSUIT_LEAD, dt_s, speed_mps, "path")
    return _pursue(start, ref[:, :2], dt_s, speed_mps, v_bounds, omega_max, straight_steps)


def _wrap(angle: float) -> float:
    """``angle`` (rad) wrapped to [-pi, pi], bit for bit ``np.angle(np.exp(1j * angle))``
    (numpy's complex exp of an imaginary number is libm's cos and sin, and ``np.angle`` is
    ``np.arctan2`` of them) at half its cost: one numpy call instead of two and a complex."""
    return float(np.arctan2(math.sin(angle), math.cos(angle)))


def _pursue(
    start: np.ndarray,
    ref_xy: np.ndarray,
    dt_s: float,
    speed_mps: float,
    v_bounds: tuple[float, float],
    omega_max: float,
    straight_steps: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The pursuit of :func:`initial_guess` along reference points ``ref_xy`` (H + lead, 2),
    stepped with Python floats (numpy array elements cost ~10x per step). ``hypot``,
    ``arctan2`` are numpy's: ``math``'s differ in the last bit (for 1 in 13 ``atan2`` calls,
    1 in 170 ``hypot`` calls), and the guess is to stay bit for bit what it was, so the
    loop's episodes do not change (the wrap: :func:`_wrap`)."""
    horizon = ref_xy.shape[0] - PURSUIT_LEAD
    tx, ty = ref_xy[:, 0].tolist(), ref_xy[:, 1].tolist()
    x, y, th = (float(v) for v in start)
    v_lo, v_hi = float(v_bounds[0]), min(float(v_bounds[1]), max(speed_mps, float(v_bounds[0])))
    lead_t = PURSUIT_LEAD * dt_s
    out_s = [(x, y, th)]
    out_c = []
    for k in range(horizon):
        dx, dy = tx[k + PURSUIT_LEAD - 1] - x, ty[k + PURSUIT_LEAD - 1] - y
        dist = float(np.hypot(dx, dy))
        err = _wrap(float(np.arctan2(dy, dx)) - th) if dist > 1e-9 else 0.0
        w = min(max(err / lead_t, -omega_max), omega_max)
        v = dist / lead_t * max(math.cos(err), 0.0)
        if k < straight_steps:
            v, w = speed_mps, 0.0
        v = min(max(v, v_lo), v_hi)
        mid = th + 0.5 * dt_s * w
        x, y, th = x + dt_s * v * math.cos(mid), y + dt_s * v * math.sin(mid), th + dt_s * w
        out_s.append((x, y, th))
        out_c.append((v, w))
    return np.array(out_s), np.array(out_c).reshape(horizon, 2)


def hold_before_walls(
    states: np.ndarray,
    controls: np.ndarray,
    walls: np.ndarray,
    tool_length_m: float,
    radius_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Cut a guess at its first state whose tool points come within ``radius_m`` of a wall.

    From there on the guess holds the last safe state with zero input, so the solver starts
    on the near side of the walls rather than straddling one (which IPOPT reports as locally
    infeasible). Returns new arrays.
    """
    states, controls = states.copy(), controls.copy()
    if walls.shape[0] == 0:
        return states, controls
    pts = tool_points(states, tool_length_m).reshape(-1, 2)  # tips, left ends, right ends
    near = np.asarray((points_to_walls(pts, walls) < radius_m).reshape(3, -1).any(axis=0))
    bad = np.flatnonzero(near[1:]) + 1  # the start (row 0) is given
    if bad.size:
        k = int(bad[0])
        states[k:] = states[k - 1]
        controls[k - 1 :] = 0.0
    return states, controls


LEAD_INS = (0, 4, 8, 12)
"""Straight lead-ins (steps) tried by :func:`cold_guess`."""


def cold_guess(
    start: np.ndarray,
    path: np.ndarray,
    settings: MPCSettings,
    speed_mps: float,
    walls: np.ndarray,
    radius_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The initial guess of a cold solve: :func:`initial_guess` cut by
    :func:`hold_before_walls`, with the straight lead-in of ``LEAD_INS`` that runs longest
    before it must hold (ties: the shortest lead-in).

    A tool near a wall whose crossbar would hit it when turning on the spot toward the path
    (e.g. just after a push, heading away from the gate) otherwise gets a guess that holds
    still at the start, from which the SQP does not find the way around.
    """
    s = settings
    best: tuple[int, np.ndarray, np.ndarray] | None = None
    ref = reference_states(path, start, s.horizon + PURSUIT_LEAD, s.dt_s, speed_mps, "path")
    for lead in LEAD_INS:
        st, co = _pursue(
            start, ref[:, :2], s.dt_s, speed_mps, (s.v_min_mps, s.v_max_mps), s.omega_max_rps,
            lead,
        )  # fmt: skip
        st, co = hold_before_walls(st, co, walls, s.tool_length_m, radius_m)
        moving = np.flatnonzero(np.any(co != 0.0, axis=1))
        runs = int(moving[-1]) + 1 if moving.size else 0
        if best is None or runs > best[0]:
            best = (runs, st, co)
        if runs == s.horizon:
            break
    assert best is not None
    return best[1], best[2]


def fallback_states(path: np.ndarray, start: np.ndarray, horizon: int) -> np.ndarray:
    """The unrefined path from the start, resampled to (H+1, 3) evenly by arc length."""
    pts = np.vstack([start[:2], path]) if np.linalg.norm(path[0] - start[:2]) > 1e-9 else path
    pts = dedupe_path(pts)
    if pts.shape[0] == 1:
        return np.tile(start, (horizon + 1, 1))
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    sk = np.linspace(0.0, cum[-1], horizon + 1)
    idx = np.clip(np.searchsorted(cum, sk, side="right") - 1, 0, seg.shape[0] - 1)
    t = (sk - cum[idx]) / lengths[idx]
    xy = pts[idx] + t[:, None] * seg[idx]
    heading = np.arctan2(seg[idx, 1], seg[idx, 0])
    heading[0] = start[2]
    return np.column_stack([xy, heading])


def dynamics_residual(states: np.ndarray, controls: np.ndarray, dt_s: float) -> float:
    """Largest deviation (m or rad) of ``states`` (H+1, 3) from the midpoint-heading unicycle
    driven by ``controls`` (H, 2) from ``states[0]``, step by step (numpy, independent of the
    CasADi model)."""
    x, v, w = states[:-1], controls[:, 0], controls[:, 1]
    mid = x[:, 2] + 0.5 * dt_s * w
    pred = np.column_stack(
        [x[:, 0] + dt_s * v * np.cos(mid), x[:, 1] + dt_s * v * np.sin(mid), x[:, 2] + dt_s * w]
    )
    return float(np.max(np.abs(pred - states[1:]))) if states.shape[0] > 1 else 0.0
