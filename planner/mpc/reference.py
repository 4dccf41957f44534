"""References, initial guesses and the clearance check of the MPC (table frame, metres).

Kept free of CasADi: the clearance check here is plain numpy geometry, independent of the
smooth formulation the solver sees, so it can be used to verify (and downgrade) solver output.
"""

from __future__ import annotations

import numpy as np

from planner.geometry import point_segment_distance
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
    states = np.zeros((horizon + 1, 3))
    controls = np.zeros((horizon, 2))
    states[0] = start
    for k in range(horizon):
        x, y, th = states[k]
        target = ref[k + PURSUIT_LEAD - 1, :2]
        d = target - (x, y)
        dist = float(np.hypot(d[0], d[1]))
        err = float(np.angle(np.exp(1j * (np.arctan2(d[1], d[0]) - th)))) if dist > 1e-9 else 0.0
        w = float(np.clip(err / (PURSUIT_LEAD * dt_s), -omega_max, omega_max))
        v = dist / (PURSUIT_LEAD * dt_s) * max(np.cos(err), 0.0)
        if k < straight_steps:
            v, w = speed_mps, 0.0
        v = float(np.clip(v, v_bounds[0], min(v_bounds[1], max(speed_mps, v_bounds[0]))))
        mid = th + 0.5 * dt_s * w
        states[k + 1] = (x + dt_s * v * np.cos(mid), y + dt_s * v * np.sin(mid), th + dt_s * w)
        controls[k] = (v, w)
    return states, controls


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
    pts = tool_points(states, tool_length_m)
    near = np.zeros(states.shape[0], dtype=bool)
    for a, b in walls:
        for track in pts:
            near |= point_segment_distance(track, a, b) < radius_m
    near[0] = False  # the start is given
    bad = np.flatnonzero(near)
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
    for lead in LEAD_INS:
        st, co = initial_guess(
            start, path, s.horizon, s.dt_s, speed_mps, (s.v_min_mps, s.v_max_mps),
            s.omega_max_rps, straight_steps=lead,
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


def tool_points(states: np.ndarray, tool_length_m: float) -> np.ndarray:
    """Tooltip and both crossbar ends for each state: (3, n, 2) = tip, left end, right end."""
    normal = np.column_stack([-np.sin(states[:, 2]), np.cos(states[:, 2])])
    tip = states[:, :2]
    half = tool_length_m / 2
    return np.stack([tip, tip + half * normal, tip - half * normal])


def _segments_distance(p0: np.ndarray, p1: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (n,) between segments p0[i]-p1[i] (n, 2) and the segment a-b (2,)."""
    d = np.minimum.reduce(
        [
            point_segment_distance(p0, a, b),
            point_segment_distance(p1, a, b),
            _point_to_segments(a, p0, p1),
            _point_to_segments(b, p0, p1),
        ]
    )

    def cross(o: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (
            v[..., 0] - o[..., 0]
        )

    d1 = cross(a, b, p0)
    d2 = cross(a, b, p1)
    d3 = cross(p0, p1, a)
    d4 = cross(p0, p1, b)
    crossing = (d1 * d2 < 0) & (d3 * d4 < 0)
    return np.where(crossing, 0.0, d)


def _point_to_segments(q: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Distance (n,) from the point q (2,) to each segment p0[i]-p1[i]."""
    ab = p1 - p0
    denom = np.einsum("ij,ij->i", ab, ab)
    t = np.where(denom > 0, np.einsum("ij,ij->i", q - p0, ab) / np.where(denom > 0, denom, 1), 0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(p0 + t[:, None] * ab - q, axis=1)


def clearance_tracks(
    states: np.ndarray, walls: np.ndarray, tool_length_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) from the tool to the nearest wall, per state and per straight piece.

    Returns:
        per_state: (n,) for the tooltip, both crossbar ends and the whole crossbar segment at
            each state; per_piece: (n-1,) for the straight chords of the tooltip and of both
            crossbar ends between consecutive states. ``inf`` without walls.
    """
    n = states.shape[0]
    per_state = np.full(n, np.inf)
    per_piece = np.full(max(n - 1, 0), np.inf)
    pts = tool_points(states, tool_length_m)
    for a, b in walls:
        for track in pts:
            per_state = np.minimum(per_state, point_segment_distance(track, a, b))
            if n > 1:
                per_piece = np.minimum(per_piece, _segments_distance(track[:-1], track[1:], a, b))
        per_state = np.minimum(per_state, _segments_distance(pts[1], pts[2], a, b))
    return per_state, per_piece


def min_clearance(states: np.ndarray, walls: np.ndarray, tool_length_m: float) -> float:
    """Smallest distance (m) from the tool to any wall.

    Checked for the tooltip and both crossbar ends at every state and along the straight chord
    between consecutive states, and for the whole crossbar segment at every state. ``inf``
    without walls. The start state counts too.
    """
    if walls.shape[0] == 0:
        return float("inf")
    per_state, per_piece = clearance_tracks(states, walls, tool_length_m)
    return float(min(per_state.min(), per_piece.min(initial=np.inf)))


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
