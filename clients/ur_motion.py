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


def drop_short_steps(poses: np.ndarray, min_step_m: float) -> np.ndarray:
    """Remove waypoints closer than ``min_step_m`` to the previous kept one (keep the last)."""
    p = np.asarray(poses, dtype=float)
    keep = [0]
    for i in range(1, p.shape[0]):
        if np.linalg.norm(p[i, :3] - p[keep[-1], :3]) >= min_step_m:
            keep.append(i)
    if keep[-1] != p.shape[0] - 1:
        keep[-1] = p.shape[0] - 1
    return p[keep]


def servo_samples(poses: np.ndarray, speed_mps: float, dt_s: float) -> np.ndarray:
    """Poses (m, 6) spaced ``speed * dt`` apart along the path, for servoL at rate 1/dt.

    Positions are interpolated linearly by arc length; the rotation vector of the nearest
    preceding waypoint is held (headings change slowly along a refined path).
    """
    p = np.asarray(poses, dtype=float)
    seg = np.linalg.norm(np.diff(p[:, :3], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total <= 0:
        return p[-1:].copy()
    n = int(np.ceil(total / (speed_mps * dt_s))) + 1
    q = np.linspace(0.0, total, n)
    out = np.empty((n, 6))
    for k in range(3):
        out[:, k] = np.interp(q, s, p[:, k])
    idx = np.clip(np.searchsorted(s, q, side="right") - 1, 0, p.shape[0] - 1)
    out[:, 3:] = p[idx, 3:]
    out[-1] = p[-1]
    return out
