"""The geometry and safety rules every stroke path obeys (table frame, metres, radians).

Reach clipping (the table and, past the gate plane, the opening), the touch-down clearing
(the crossbar is lowered where it covers no particle), the sideways crossbar-end shift that
keeps the crossbar clear of the walls on an unrefined path (at its points and swept between
them), and the region check. The stroke
planner (``planner.stroke.plan``) applies them; executors never change a path.
"""

from __future__ import annotations

import numpy as np

from planner.geometry import point_segment_distance
from planner.workspace import Workspace

MIN_STEP_M = 1e-3
CROSSBAR_SAMPLES = 21
DENSIFY_STEP_M = 0.01
TOUCHDOWN_MARGIN_M = 0.003  # crossbar clearance from particle edges at touch-down
MAX_RETREAT_M = 0.08  # how far back a touch-down may move to find a clear spot
EDGE_M = 0.005  # keep the tooltip this far inside the table's edges
SWEEP_ALIGN_M = 0.05  # straight run along the gate axis before the opening
BEYOND_GATE_M = 0.025  # how far past the gate plane a push may go (the region allows 0.03)


def path_headings(path: np.ndarray) -> np.ndarray:
    """Direction of travel (radians) at each point of a polyline (m, 2); the last repeats."""
    d = np.diff(path, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.append(h, h[-1])


def drop_short_steps(path: np.ndarray, headings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove points closer than 1 mm to the previous kept point (the MPC's tail dwells)."""
    keep = [0]
    for i in range(1, path.shape[0]):
        if np.linalg.norm(path[i] - path[keep[-1]]) >= MIN_STEP_M:
            keep.append(i)
    if len(keep) < 2:
        keep = [0, path.shape[0] - 1]
    return path[keep], headings[keep]


def densify(path: np.ndarray, step_m: float) -> np.ndarray:
    """The polyline (m, 2) resampled with points at most ``step_m`` apart (corners kept)."""
    pts = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step_m)))
        pts.append(a + np.linspace(0, 1, k + 1)[1:, None] * (b - a))
    return np.vstack(pts)


def crossbar_clearance(
    point: np.ndarray, heading: float, walls: np.ndarray, tool_length_m: float
) -> float:
    """Smallest distance (m) from the T-tool's crossbar at ``point``/``heading`` to any wall
    segment (k, 2, 2), inf with no wall; the crossbar is perpendicular to the heading, centred on
    the point."""
    n = np.array([-np.sin(heading), np.cos(heading)])
    bar = point + np.linspace(-0.5, 0.5, CROSSBAR_SAMPLES)[:, None] * tool_length_m * n
    return min(
        (float(point_segment_distance(bar, w[0], w[1]).min()) for w in walls), default=np.inf
    )


def keep_crossbar_clear(
    path: np.ndarray,
    headings: np.ndarray,
    walls: np.ndarray,
    tool_length_m: float,
    clearance_m: float,
) -> np.ndarray:
    """Shift each path point sideways (along the crossbar) by the least amount that keeps the
    whole crossbar ``clearance_m`` from every wall, so a sweep along a wall runs with the
    crossbar's end at the wall instead of through it. Points already clear stay put; a point
    no shift up to one tool length can clear stays put too (the MPC status says why)."""
    out = path.copy()
    for i, (p, h) in enumerate(zip(path, headings, strict=True)):
        out[i] = _shifted_clear(p, float(h), walls, tool_length_m, clearance_m)
    return out


def _shifted_clear(
    p: np.ndarray, h: float, walls: np.ndarray, tool_length_m: float, clearance_m: float
) -> np.ndarray:
    """``p`` shifted along the crossbar by the least amount (1/40 tool length steps, up to
    one tool length) that clears every wall by ``clearance_m``; ``p`` itself when none does."""
    n = np.array([-np.sin(h), np.cos(h)])
    for k in range(81):
        s = 0.0 if k == 0 else (1 if k % 2 else -1) * ((k + 1) // 2) * tool_length_m / 40
        if crossbar_clearance(p + s * n, h, walls, tool_length_m) >= clearance_m:
            return p + s * n
    return p


SWEEP_STEP_M = 0.002
"""Sampling step along a segment of the swept-crossbar rule (the robot's guard samples 5 mm)."""
SWEEP_SLACK_M = 0.0005
"""How much less than ``clearance_m`` a swept crossbar may come to a wall at a sample between
points. Between samples the bar is at most ``SWEEP_STEP_M / 2`` from one, so the sweep keeps
``clearance_m - SWEEP_SLACK_M - SWEEP_STEP_M / 2`` (5.5 mm for 7 mm): clear of a 1 cm wall's
face, the robot guard's limit (half the wall's thickness from its centre line)."""


def keep_sweep_clear(
    path: np.ndarray,
    headings: np.ndarray,
    walls: np.ndarray,
    tool_length_m: float,
    clearance_m: float,
    passes: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    """Points (and their headings) inserted where the crossbar, swept straight from one path
    point to the next, would come within ``clearance_m - SWEEP_SLACK_M`` of a wall.

    The executors move the tool in a straight line between poses, with the heading switching
    halfway (as the robot's safety guard checks it), so two points that are each clear can
    still have the crossbar cut a wall's end between them (e.g. where the sideways shift of
    :func:`keep_crossbar_clear` starts). Each offending sample, ``SWEEP_STEP_M`` apart, is
    inserted shifted as that rule shifts a point; repeated up to ``passes`` times. Samples no
    shift can clear are left out (the path keeps its points).

    Returns:
        (path (m', 2), headings (m',)), m' >= m: when no pass needed to insert a point, the
        whole sweep keeps ``clearance_m - SWEEP_SLACK_M - SWEEP_STEP_M / 2`` (see there).
    """
    path = np.asarray(path, dtype=float)
    headings = np.asarray(headings, dtype=float)
    if walls.shape[0] == 0 or path.shape[0] < 2:
        return path, headings
    limit = clearance_m - SWEEP_SLACK_M
    for _ in range(passes):
        pts, hs = [path[0]], [float(headings[0])]
        for a, b, ha, hb in zip(path[:-1], path[1:], headings[:-1], headings[1:], strict=True):
            k = max(1, int(np.ceil(np.linalg.norm(b - a) / SWEEP_STEP_M)))
            for t in np.linspace(0.0, 1.0, k + 1)[1:-1]:
                h = float(ha if t < 0.5 else hb)
                p = a + t * (b - a)
                if crossbar_clearance(p, h, walls, tool_length_m) >= limit:
                    continue
                q = _shifted_clear(p, h, walls, tool_length_m, clearance_m)
                if q is not p:
                    pts.append(q)
                    hs.append(h)
            pts.append(b)
            hs.append(float(hb))
        if len(pts) == path.shape[0]:
            break
        path, headings = np.array(pts), np.array(hs)
    return path, headings


def free_edge_clearance(point: np.ndarray, heading: float, ws: Workspace) -> float:
    """Least distance (m) from the crossbar's two ends at ``point`` (2,) / ``heading`` to the
    table's free edges (the back, ``x = table_x[0]``, and the sides, ``y = table_y[0]`` and
    ``y = table_y[1]``; the gate side is walled), inward positive: negative when an end
    overhangs an edge."""
    n = np.array([-np.sin(heading), np.cos(heading)]) * ws.tool_length_m / 2
    ends = np.array([point + n, point - n])
    return float(
        min(
            (ends[:, 0] - ws.table_x[0]).min(),
            (ends[:, 1] - ws.table_y[0]).min(),
            (ws.table_y[1] - ends[:, 1]).min(),
        )
    )


def clear_touchdown(
    path: np.ndarray,
    headings: np.ndarray,
    particles: np.ndarray,
    ws: Workspace,
    back_off_m: float,
    edge_margin_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Prepend a touch-down point so the tool is lowered where its crossbar covers no particle.

    The stroke lowers the tool ``back_off_m`` behind ``path[0]``; lowering the crossbar onto
    particles squeezes them out sideways (in the twin they roll off the table), so the start is
    moved back along the first heading, 5 mm at a time, until the crossbar is a particle
    radius plus a margin clear of every particle centre, or the table edge is reached. With
    ``edge_margin_m`` > 0 the retreat also stops before the crossbar lowered there would
    come nearer a free edge than that margin (or than it is at ``path[0]``, when already
    nearer): a retreat toward an edge would lower the bar's end over it. (Development seed 2
    at 500 candies ran the same with it as without: its 5 losses come from pushes that start
    at candies already at the edge, beyond what the keep-off shift can reach.)
    """
    if particles.shape[0] == 0:
        return path, headings
    h = headings[0]
    back = -np.array([np.cos(h), np.sin(h)])
    n = np.array([-np.sin(h), np.cos(h)])
    bar = np.linspace(-0.5, 0.5, CROSSBAR_SAMPLES)[:, None] * ws.tool_length_m * n
    need = ws.particle_radius_m + TOUCHDOWN_MARGIN_M
    lo = np.array([ws.table_x[0], ws.table_y[0]]) + EDGE_M + back_off_m
    hi = np.array([ws.gate_x, ws.table_y[1]]) - EDGE_M - back_off_m
    best = path[0]
    keep = min(edge_margin_m, free_edge_clearance(path[0] + back_off_m * back, h, ws))
    for k in range(int(MAX_RETREAT_M / 0.005) + 1):
        start = path[0] + k * 0.005 * back
        if np.any(start < lo) or np.any(start > hi):
            break
        if k and edge_margin_m > 0 and free_edge_clearance(start + back_off_m * back, h, ws) < keep:
            break
        best = start
        touch = start + back_off_m * back + bar
        d = np.linalg.norm(particles[None, :, :] - touch[:, None, :], axis=2)
        if d.min() >= need:
            break
    if np.allclose(best, path[0]):
        return path, headings
    return np.vstack([best, path]), np.concatenate([[h], headings])


def clip_to_reach(path: np.ndarray, ws: Workspace) -> np.ndarray:
    """Clip a tooltip path to the table and, beyond the gate plane, to the opening (at most
    ``BEYOND_GATE_M`` past it), the region the twin and the robot accept."""
    out = path.copy()
    out[:, 0] = np.clip(out[:, 0], ws.table_x[0] + EDGE_M, ws.gate_x + BEYOND_GATE_M)
    out[:, 1] = np.clip(out[:, 1], ws.table_y[0] + EDGE_M, ws.table_y[1] - EDGE_M)
    beyond = out[:, 0] > ws.gate_x
    half = ws.gate_opening_m / 2 - EDGE_M
    out[beyond, 1] = np.clip(out[beyond, 1], -half, half)
    return out


def allowed_region(points: np.ndarray, workspace: Workspace, gate_entry_m: float) -> np.ndarray:
    """Mask (n,) of tooltip positions (n, 2) the tool may visit: the table top (edges
    included) and, through the opening, up to ``gate_entry_m`` beyond the gate plane."""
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
        & (x <= workspace.gate_x + gate_entry_m + tol)
        & (np.abs(y) <= workspace.gate_opening_m / 2 + tol)
    )
    return on_table | in_gate


def sweep_path(points: np.ndarray, ws: Workspace) -> np.ndarray:
    """The gate sweep for a group the action tree refuses (its contour encloses the gate):
    from behind its particle farthest from the gate, straight at the gate, square through
    the opening (p, 2)."""
    far = points[int(np.argmax(np.linalg.norm(points - ws.gate, axis=1)))]
    d = ws.gate - far
    n = float(np.linalg.norm(d))
    u = d / n if n > 1e-9 else ws.gate_direction
    start = far - 2 * ws.particle_radius_m * u
    path = np.vstack(
        [
            start,
            ws.gate - SWEEP_ALIGN_M * ws.gate_direction,
            ws.gate + BEYOND_GATE_M * ws.gate_direction,
        ]
    )
    if float(np.dot(path[1] - start, ws.gate_direction)) <= 0:  # already at the gate: go straight
        path = path[[0, 2]]
    return path
