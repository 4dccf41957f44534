"""Tool-to-wall distances of the MPC's independent clearance check (numpy, table frame, m).

Every segment of the tool (the tooltip and both crossbar ends at each state as degenerate
segments, the crossbar at each state, the straight chords of the three points between
states) against every wall in one broadcast, instead of one numpy pass per wall and track.
Kept free of CasADi: this is the check that verifies (and downgrades) solver output.
"""

from __future__ import annotations

import numpy as np


def tool_points(states: np.ndarray, tool_length_m: float) -> np.ndarray:
    """Tooltip and both crossbar ends for each state: (3, n, 2) = tip, left end, right end."""
    normal = np.column_stack([-np.sin(states[:, 2]), np.cos(states[:, 2])])
    tip = states[:, :2]
    half = tool_length_m / 2
    return np.stack([tip, tip + half * normal, tip - half * normal])


def _point_to_segments(q: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Distance from points ``q`` (..., 2) to segments p0-p1 (..., 2), broadcast."""
    ab = p1 - p0
    denom = np.einsum("...i,...i->...", ab, ab)
    safe = np.where(denom > 0, denom, 1.0)
    t = np.where(denom > 0, np.einsum("...i,...i->...", q - p0, ab) / safe, 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(p0 + t[..., None] * ab - q, axis=-1)


def _cross(o: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (
        v[..., 0] - o[..., 0]
    )


def points_to_walls(points: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """Distance (m,) from each of ``points`` (m, 2) to the nearest of ``walls`` (k, 2, 2);
    ``inf`` without walls."""
    if walls.shape[0] == 0:
        return np.full(points.shape[0], np.inf)
    return _point_to_segments(points[:, None, :], walls[None, :, 0, :], walls[None, :, 1, :]).min(
        axis=1
    )


def segments_to_walls(p0: np.ndarray, p1: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """Distance (m,) from each segment p0[i]-p1[i] ((m, 2) each; equal ends: a point) to
    the nearest of ``walls`` (k, 2, 2); ``inf`` without walls.

    The distance of two segments is the least of the four end-to-segment distances unless
    they properly cross (then 0).
    """
    if walls.shape[0] == 0:
        return np.full(p0.shape[0], np.inf)
    s0, s1 = p0[:, None, :], p1[:, None, :]  # (m, 1, 2)
    a, b = walls[None, :, 0, :], walls[None, :, 1, :]  # (1, k, 2)
    d = np.minimum(
        np.minimum(_point_to_segments(s0, a, b), _point_to_segments(s1, a, b)),
        np.minimum(_point_to_segments(a, s0, s1), _point_to_segments(b, s0, s1)),
    )
    crossing = (_cross(a, b, s0) * _cross(a, b, s1) < 0) & (
        _cross(s0, s1, a) * _cross(s0, s1, b) < 0
    )
    return np.where(crossing, 0.0, d).min(axis=1)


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
    if walls.shape[0] == 0:
        return np.full(n, np.inf), np.full(max(n - 1, 0), np.inf)
    tip, left, right = tool_points(states, tool_length_m)
    # per state: the crossbar segment left-right holds its ends; the tooltip as a point
    heads = np.concatenate([tip, left])
    tails = np.concatenate([tip, right])
    if n > 1:
        heads = np.concatenate([heads, tip[:-1], left[:-1], right[:-1]])
        tails = np.concatenate([tails, tip[1:], left[1:], right[1:]])
    d = segments_to_walls(heads, tails, walls)
    per_state = np.minimum(d[:n], d[n : 2 * n])
    per_piece = d[2 * n :].reshape(3, n - 1).min(axis=0) if n > 1 else np.full(0, np.inf)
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
