"""Path arithmetic for UR motions: blend radii, durations and servo samples (base frame)."""

from __future__ import annotations

import numpy as np


def blend_radii(poses: np.ndarray, blend_m: float) -> np.ndarray:
    """Blend radius (n,) per waypoint of a moveL path list.

    The controller refuses blends that overlap, so each radius is at most 45 % of the shorter
    neighbouring segment; the first and last waypoints get 0 (stop exactly there).
    """
    p = np.asarray(poses, dtype=float)[:, :3]
    n = p.shape[0]
    r = np.zeros(n)
    if n < 3 or blend_m <= 0:
        return r
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    r[1:-1] = np.minimum(blend_m, 0.45 * np.minimum(seg[:-1], seg[1:]))
    return r


def path_length_m(poses: np.ndarray) -> float:
    """Length of the polyline through the positions of ``poses`` (n, 6), metres."""
    p = np.asarray(poses, dtype=float)[:, :3]
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if p.shape[0] > 1 else 0.0


def expected_duration_s(poses: np.ndarray, speed_mps: float, accel_mps2: float) -> float:
    """Duration of a trapezoidal-speed traversal of the path (a lower bound for the real move)."""
    length = path_length_m(poses)
    ramp = speed_mps / accel_mps2
    return length / speed_mps + ramp + 0.1 * np.asarray(poses).shape[0]


def movel_path_list(
    poses: np.ndarray, speed_mps: float, accel_mps2: float, blend_m: float
) -> list[list[float]]:
    """ur_rtde's ``moveL(path)`` list: ``[x, y, z, rx, ry, rz, speed, accel, blend]`` per pose.

    Only inner waypoints blend: the first two and last two poses are reached exactly (radius
    0), as where the tool touches down on or lifts off a rack.
    """
    p = np.asarray(poses, dtype=float)
    radii = np.zeros(p.shape[0])
    if p.shape[0] > 4:
        radii[1:-1] = blend_radii(p[1:-1], blend_m)
    return [
        [*map(float, q), float(speed_mps), float(accel_mps2), float(r)]
        for q, r in zip(p, radii, strict=True)
    ]


def timed_samples(poses: np.ndarray, times_s: np.ndarray, dt_s: float) -> np.ndarray:
    """Poses (n, 6) of a timed base-frame path (k, 6) with times (k,) every ``dt_s``, for
    servoL at rate 1/dt: positions linear in time, orientations along the shortest rotation
    between consecutive poses."""
    from clients.poses import matrix_to_rotvec, rotvec_to_matrix

    p = np.asarray(poses, dtype=float)
    t = np.asarray(times_s, dtype=float)
    n = max(1, int(np.ceil(t[-1] / dt_s - 1e-9)))
    q = np.minimum(np.arange(n + 1) * dt_s, t[-1])
    idx = np.clip(np.searchsorted(t, q, side="right") - 1, 0, p.shape[0] - 2)
    span = np.maximum(t[idx + 1] - t[idx], 1e-12)
    u = np.clip((q - t[idx]) / span, 0.0, 1.0)
    out = np.empty((q.shape[0], 6))
    out[:, :3] = p[idx, :3] + u[:, None] * (p[idx + 1, :3] - p[idx, :3])
    for j, (i, f) in enumerate(zip(idx, u, strict=True)):
        R0, R1 = rotvec_to_matrix(p[i, 3:]), rotvec_to_matrix(p[i + 1, 3:])
        out[j, 3:] = matrix_to_rotvec(R0 @ rotvec_to_matrix(f * matrix_to_rotvec(R0.T @ R1)))
    return out


def max_speed_mps(poses: np.ndarray, times_s: np.ndarray) -> float:
    """The fastest TCP speed (m/s) between consecutive timed poses (k, 6)."""
    d = np.linalg.norm(np.diff(np.asarray(poses, dtype=float)[:, :3], axis=0), axis=1)
    dt = np.diff(np.asarray(times_s, dtype=float))
    moving = d > 1e-9
    if not np.any(moving):
        return 0.0
    return float(np.max(d[moving] / np.maximum(dt[moving], 1e-9)))
