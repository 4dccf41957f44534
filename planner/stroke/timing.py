"""Times for a stroke's poses: the slide at a constant speed or at the MPC's speeds, and the
lower/lift legs (table frame, metres, seconds).

The slide slows where the heading turns so the crossbar's ends move no faster than the tool
speed (``StrokeSettings.turn_arm_m``): a crossbar swung round a corner at full speed bats
candies off the table.
"""

from __future__ import annotations

import numpy as np

from planner.stroke.value import StrokeSettings

MIN_SPEED_MPS = 0.01  # an MPC step slower than this (its start or its end) is timed at it


def unwrap(headings: np.ndarray) -> np.ndarray:
    """Headings (m,) shifted by multiples of 2 pi so each lies within pi of the previous."""
    h = np.asarray(headings, dtype=float).copy()
    for i in range(1, h.shape[0]):
        h[i] = h[i - 1] + (h[i] - h[i - 1] + np.pi) % (2 * np.pi) - np.pi
    return h


def mpc_speeds(path: np.ndarray, states: np.ndarray, dt_s: float) -> np.ndarray:
    """The MPC's speed (m/s) at each segment of ``path`` (m, 2): its per-step displacement
    speed at the segment's mid-point arc length along the refined ``states`` (H+1, 3)."""
    steps = np.linalg.norm(np.diff(states[:, :2], axis=0), axis=1)
    s_mid = np.concatenate([[0.0], np.cumsum(steps)])[:-1] + steps / 2
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s_path = np.concatenate([[0.0], np.cumsum(seg)])
    mids = (s_path[:-1] + s_path[1:]) / 2
    return np.interp(mids, s_mid, steps / dt_s)


def slide_times(
    path: np.ndarray,
    headings: np.ndarray,
    settings: StrokeSettings,
    speeds: np.ndarray | None = None,
) -> np.ndarray:
    """Times (m,) from the first point for the tool to follow ``path`` (m, 2) with unwrapped
    ``headings`` (m,): each segment at its speed (``speeds`` (m-1,) m/s, default the tool
    speed), clamped to ``[MIN_SPEED_MPS, max_speed_mps]``, slowed where the heading turns."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    if speeds is None:
        v = np.full(seg.shape[0], settings.tool_speed_mps)
    else:
        v = np.clip(np.asarray(speeds, dtype=float), MIN_SPEED_MPS, settings.max_speed_mps)
    turn = np.abs(np.diff(headings)) * settings.turn_arm_m
    dur = np.maximum(seg / v, turn / min(settings.tool_speed_mps, settings.max_speed_mps))
    return np.concatenate([[0.0], np.cumsum(dur)])


def vertical_s(settings: StrokeSettings) -> float:
    """Duration (s) of lowering the tool from hover to working height (or lifting it)."""
    return (settings.hover_z_m - settings.work_z_m) / settings.lower_speed_mps
