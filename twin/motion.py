"""Tool paths: validation of herd/push paths and their per-step tooltip trajectories.

A tool pose is ``(x, y, z, yaw)``: the tooltip (centre of the crossbar's bottom face) in the
table frame, metres, and the heading (direction of travel) in radians; the crossbar lies
perpendicular to the heading.
"""

from __future__ import annotations

import numpy as np

from planner.stroke.plan import assemble_stroke
from planner.stroke.rules import allowed_region as _allowed
from planner.stroke.rules import densify
from planner.stroke.value import Stroke, StrokeSettings
from planner.workspace import Workspace
from twin.errors import InvalidPath, PathOutsideTable

MotionSettings = StrokeSettings
"""The twin's stroke settings are the planner's (``planner.stroke.StrokeSettings``)."""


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


def allowed_region(points: np.ndarray, workspace: Workspace, settings: StrokeSettings):
    """Mask (n,) of tooltip positions (n, 2) the tool may visit (``planner.stroke.rules``)."""
    return _allowed(points, workspace, settings.gate_entry_m)


def stroke_poses(stroke: Stroke, dt_s: float) -> np.ndarray:
    """Per-physics-step tool poses (k, 4) of a stroke: its first pose, then one per step."""
    return np.vstack([stroke.poses[:1], stroke.sample(dt_s)])


def part_ends(stroke: Stroke, dt_s: float) -> tuple[int, ...]:
    """Indices into :func:`stroke_poses` of the keyframes where the tool turns from a vertical
    move (lowering, lifting) to a move on the table or back (touch-down, lift-off): there the
    tool is let arrive before it goes on. Read from the poses alone, so a stroke that went
    through base-frame TCP poses (the robot's dry run) gets the same ones."""
    n = stroke_poses(stroke, dt_s).shape[0]
    z = stroke.poses[:, 2]
    vertical = np.abs(np.diff(z)) > 1e-9  # per segment
    ends = [i for i in range(1, len(z) - 1) if vertical[i - 1] != vertical[i]]
    return tuple(sorted({min(n - 1, int(round(stroke.times[i] / dt_s))) for i in ends}))


def action_stroke(path: np.ndarray, headings: np.ndarray, settings: StrokeSettings) -> Stroke:
    """The stroke for a herd/push path given as an action value: from the air, at the
    settings' tool speed, ending with a lift (``planner.stroke.plan.assemble_stroke``)."""
    from dataclasses import replace

    s = replace(settings, run_on_m=0.0)
    return assemble_stroke("left", "push", np.asarray(path), np.asarray(headings), s)


def stroke(
    path: np.ndarray,
    headings: np.ndarray,
    speed_mps: float,
    lower_speed_mps: float,
    dt_s: float,
    settings: StrokeSettings,
) -> np.ndarray:
    """Per-physics-step tool poses (k, 4) for a herd/push path given as an action value: the
    planner's stroke (``planner.stroke.plan.assemble_stroke``) at ``speed_mps``, from the air,
    ending with a lift, sampled every ``dt_s``."""
    from dataclasses import replace

    s = replace(settings, tool_speed_mps=speed_mps, lower_speed_mps=lower_speed_mps, run_on_m=0.0)
    timed = assemble_stroke("left", "push", np.asarray(path), np.asarray(headings), s)
    return stroke_poses(timed, dt_s)
