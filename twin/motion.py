"""Tool paths: validation of herd/push paths and their per-step tooltip trajectories.

A tool pose is ``(x, y, z, yaw)``: the tooltip (centre of the crossbar's bottom face) in the
table frame, metres, and the heading (direction of travel) in radians; the crossbar lies
perpendicular to the heading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.workspace import Workspace
from twin.errors import InvalidPath, PathOutsideTable


@dataclass(frozen=True)
class MotionSettings:
    """Heights and clearances of a herd/push stroke (metres).

    ``turn_arm_m`` is the crossbar's half length: while the heading turns, the stroke slows so
    the crossbar's ends move no faster than the tool speed (a crossbar swung round a corner at
    full speed bats candies off the table).
    """

    work_z_m: float = 0.002
    hover_z_m: float = 0.06
    back_off_m: float = 0.015
    gate_entry_m: float = 0.03
    check_step_m: float = 0.005
    max_points: int = 10_000
    max_length_m: float = 10.0
    turn_arm_m: float = 0.05


def validate_path(
    path: object, headings: object, workspace: Workspace, settings: MotionSettings
) -> tuple[np.ndarray, np.ndarray]:
    """Check a tooltip path and return it with one heading per point.

    The tool may visit the table top (edges included) and, through the opening, up to
    ``gate_entry_m`` beyond the gate plane. Straight segments are checked every
    ``check_step_m``.

    Args:
        path: (m, 2) waypoints, m >= 2, metres, table frame.
        headings: None (use the direction of travel) or (m,) radians.
        workspace: cell geometry.
        settings: motion settings.

    Returns:
        (path (m, 2), headings (m,)) as new float arrays.

    Raises:
        InvalidPath: wrong shape, NaN/inf, zero length.
        PathOutsideTable: a point of the polyline leaves the allowed region.
    """
    try:
        pts = np.array(path, dtype=float)
    except (TypeError, ValueError):
        raise InvalidPath(
            f"path must be an (m, 2) array of floats, got {type(path).__name__}"
        ) from None
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
        raise InvalidPath(f"path must have shape (m, 2) with m >= 2, got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InvalidPath("path holds NaN or inf")
    seg = np.diff(pts, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    if seg_len.sum() < 1e-6:
        raise InvalidPath("path has zero length (all points coincide)")
    if pts.shape[0] > settings.max_points or seg_len.sum() > settings.max_length_m:
        raise InvalidPath(
            f"path must have at most {settings.max_points} points and {settings.max_length_m} m "
            f"length, got {pts.shape[0]} points, {seg_len.sum():.2f} m"
        )
    if headings is None:
        keep = seg_len > 1e-9
        dirs = np.arctan2(seg[:, 1], seg[:, 0])
        idx = np.maximum.accumulate(np.where(keep, np.arange(len(keep)), -1))
        idx[idx < 0] = int(np.argmax(keep))  # leading repeated points take the first heading
        per_seg = dirs[idx]
        h = np.append(per_seg, per_seg[-1])
    else:
        try:
            h = np.array(headings, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidPath("headings must be an array of floats") from None
        if h.shape[0] != pts.shape[0] or not np.all(np.isfinite(h)):
            raise InvalidPath(
                f"headings must be {pts.shape[0]} finite values (one per point), got {h.shape}"
            )
    dense = densify(pts, settings.check_step_m)
    bad = ~allowed_region(dense, workspace, settings)
    if np.any(bad):
        p = dense[np.argmax(bad)]
        raise PathOutsideTable(
            f"path leaves the table at ({p[0]:.4f}, {p[1]:.4f}) m; valid: x in "
            f"[{workspace.table_x[0]}, {workspace.gate_x}], y in {workspace.table_y}, or up to "
            f"{settings.gate_entry_m} m beyond the gate with |y| <= "
            f"{workspace.gate_opening_m / 2}"
        )
    return pts, h


def allowed_region(points: np.ndarray, workspace: Workspace, settings: MotionSettings):
    """Mask (n,) of tooltip positions (n, 2) the tool may visit."""
    x, y = points[:, 0], points[:, 1]
    tol = 1e-9
    on_table = (
        (x >= workspace.table_x[0] - tol)
        & (x <= workspace.gate_x + tol)
        & (y >= workspace.table_y[0] - tol)
        & (y <= workspace.table_y[1] + tol)
    )
    in_gate = (
        (x > workspace.gate_x)
        & (x <= workspace.gate_x + settings.gate_entry_m + tol)
        & (np.abs(y) <= workspace.gate_opening_m / 2 + tol)
    )
    return on_table | in_gate


def densify(points: np.ndarray, step_m: float) -> np.ndarray:
    """The polyline through ``points`` (m, 2) sampled at most ``step_m`` apart."""
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step_m)))
        t = np.arange(1, k + 1)[:, None] / k
        out.append(a + t * (b - a))
    return np.concatenate(out)


def _unwrap_pair(a: float, b: float) -> float:
    """b shifted by a multiple of 2 pi to lie within pi of a."""
    return a + (b - a + np.pi) % (2 * np.pi) - np.pi


def stroke(
    path: np.ndarray,
    headings: np.ndarray,
    speed_mps: float,
    lower_speed_mps: float,
    dt_s: float,
    settings: MotionSettings,
) -> np.ndarray:
    """Per-physics-step tool poses (k, 4) for one herd/push stroke.

    The tool starts at hover height ``back_off_m`` behind ``path[0]`` (against the first
    heading), is lowered to the working height, slides to ``path[0]``, follows the polyline at
    ``speed_mps`` with the heading interpolated along each segment (slower where it turns, see
    ``MotionSettings.turn_arm_m``), and is lifted at the end.
    """
    h0 = float(headings[0])
    back = path[0] - settings.back_off_m * np.array([np.cos(h0), np.sin(h0)])
    pts = np.vstack([back, path])
    hs = np.concatenate([[h0], headings])
    for i in range(1, len(hs)):
        hs[i] = _unwrap_pair(hs[i - 1], hs[i])
    dz = settings.hover_z_m - settings.work_z_m
    n_lower = max(1, int(np.ceil(dz / (lower_speed_mps * dt_s))))
    z_down = settings.hover_z_m - dz * np.arange(1, n_lower + 1) / n_lower
    lower = np.column_stack([np.tile(back, (n_lower, 1)), z_down, np.full(n_lower, h0)])
    moves = []
    for i in range(len(pts) - 1):
        a, b = pts[i], pts[i + 1]
        length = float(np.linalg.norm(b - a))
        turn = abs(float(hs[i + 1] - hs[i])) * settings.turn_arm_m
        if max(length, turn) < 1e-9:
            continue
        k = max(1, int(np.ceil(max(length, turn) / (speed_mps * dt_s))))
        t = np.arange(1, k + 1)[:, None] / k
        xy = a + t * (b - a)
        yaw = hs[i] + t[:, 0] * (hs[i + 1] - hs[i])
        moves.append(np.column_stack([xy, np.full(k, settings.work_z_m), yaw]))
    end = pts[-1]
    yaw_end = float(moves[-1][-1, 3]) if moves else h0
    lift = np.column_stack([np.tile(end, (n_lower, 1)), z_down[::-1], np.full(n_lower, yaw_end)])
    return np.vstack([lower, *moves, lift])
