"""Edge keep-off: a herd's crossbar kept a margin inside the table's free edges (table frame,
metres, radians).

The table has three free edges, with nothing to stop a candy: the back (``x = table_x[0]``)
and the two sides (``y = table_y[0]``, ``y = table_y[1]``); the gate side is walled but for
the opening. A crossbar whose end runs at or over a free edge squeezes the pile's candies
sideways over it: the pile in front of the bar yields toward the free side and the candies
that flow round the bar's end drop off (development seed 0 at 500 candies, arms, on main:
18 lost in 21 actions, every one off the left edge during one of three herds and a push
whose crossbar end overhung it, reaching y 0.286-0.313 with the edge at 0.28).

:func:`keep_off_edges` shifts a herd segment (and each point of a push path) sideways
(along the crossbar, so the push direction is kept) by the least amount that keeps both
crossbar ends ``margin_m`` inside every free edge, but never so far that the path's first point (the
farthest particle the stroke is for, behind which it starts) leaves the crossbar's span less
a particle radius: a candy nearer the edge than the margin is still pushed, with the bar's
end as little past it as that allows. A crossbar within 15 degrees of square to an edge
(pushing at or away from it: the fetch of a candy from the edge side) is not shifted for
that edge (``SQUARE_SIN``).
"""

from __future__ import annotations

import math

import numpy as np

from planner.errors import InvalidInput
from planner.workspace import Workspace

EDGE_MARGIN_M = 0.025
"""Default keep-off margin of the crossbar's ends from the free edges (about two candy
diameters)."""
SQUARE_SIN = math.sin(math.radians(15.0))
"""A crossbar within 15 degrees of square to an edge (|crossbar direction . edge normal|
below this) pushes at or away from that edge: a shift along the bar, at most its reach,
would move its ends less than 11 mm toward or away from it, so that edge is left out."""


def free_edges(ws: Workspace) -> tuple[tuple[np.ndarray, float], ...]:
    """The free edges as half-planes ``u . x >= c`` of the table top: (inward unit normal u
    (2,), offset c), back, right side (y min), left side (y max)."""
    return (
        (np.array([1.0, 0.0]), ws.table_x[0]),
        (np.array([0.0, 1.0]), ws.table_y[0]),
        (np.array([0.0, -1.0]), -ws.table_y[1]),
    )


def _constraints(points: np.ndarray, heading: float, ws: Workspace, margin_m: float):
    """(un, b) per point and free edge: the bar at ``point + s n`` keeps both ends
    ``margin_m`` inside that edge iff ``s * un >= b``; edges square to the bar left out."""
    n = np.array([-math.sin(heading), math.cos(heading)])
    half = ws.tool_length_m / 2
    out = []
    for u, c in free_edges(ws):
        un = float(u @ n)
        if abs(un) < SQUARE_SIN:
            continue  # the bar is (nearly) square to this edge: left out
        for q in points:
            out.append((un, margin_m + c + half * abs(un) - float(u @ q)))
    return out


def edge_shift(
    points: np.ndarray, heading: float, ws: Workspace, margin_m: float, reach_m: float
) -> float:
    """The shift s (m) along the crossbar direction n = (-sin h, cos h) that keeps both ends
    of the crossbar at every ``points + s n`` (k, 2) ``margin_m`` inside every free edge,
    nearest 0 within ``[-reach_m, reach_m]``; where none in that range does, the one there
    with the largest least clearance (ties: nearest 0, on a 0.5 mm grid), so a shift never
    brings the bar nearer an edge than no shift."""
    lo, hi = -reach_m, reach_m
    cons = _constraints(np.atleast_2d(points), heading, ws, margin_m)
    for un, b in cons:
        if un > 0:
            lo = max(lo, b / un)
        else:
            hi = min(hi, b / un)
    if lo <= hi:
        return float(min(max(0.0, lo), hi))
    grid = np.linspace(-reach_m, reach_m, 2 * int(math.ceil(reach_m / 0.0005)) + 1)
    worst = np.min([grid * un - b for un, b in cons], axis=0)  # least clearance - margin
    best = np.lexsort((np.abs(grid), -np.round(worst, 9)))[0]
    return float(grid[best])


def keep_off_edges(path: np.ndarray, ws: Workspace, margin_m: float = EDGE_MARGIN_M) -> np.ndarray:
    """A herd or push path (m, 2) shifted along its crossbar so the crossbar keeps
    ``margin_m`` from the free edges (module doc). A straight path (a herd segment) moves as
    one, by the shift its two ends need at the segment's heading; a longer path (a push)
    moves each point by the shift it needs at the heading of the segment it starts (the last
    at the heading it arrives with), so the run to the gate, which needs none, stays on the
    gate's axis. Every shift is at most the crossbar's half length less a particle radius,
    so the first point stays under the bar. Segments shorter than 1 mm are not moved.

    Raises:
        InvalidInput: a path that is not finite (m, 2) with m >= 2, or a negative margin.
    """
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[0] < 2 or p.shape[1] != 2 or not np.all(np.isfinite(p)):
        raise InvalidInput(f"a stroke path must be finite (m, 2), m >= 2, got {p.shape}")
    if not (math.isfinite(margin_m) and margin_m >= 0):
        raise InvalidInput(f"edge margin must be a finite length >= 0, got {margin_m!r}")
    reach = max(ws.tool_length_m / 2 - ws.particle_radius_m, 0.0)
    d = np.diff(p, axis=0)
    long = np.linalg.norm(d, axis=1) >= 1e-3
    h = np.arctan2(d[:, 1], d[:, 0])
    if p.shape[0] == 2:
        if not long[0]:
            return p
        n = np.array([-math.sin(h[0]), math.cos(h[0])])
        return p + edge_shift(p, float(h[0]), ws, margin_m, reach) * n
    out = p.copy()
    for i in range(p.shape[0]):
        k = min(i, p.shape[0] - 2)  # the segment the point starts, the last the one it ends
        if not long[k]:
            continue
        n = np.array([-math.sin(h[k]), math.cos(h[k])])
        out[i] = p[i] + edge_shift(p[i : i + 1], float(h[k]), ws, margin_m, reach) * n
    return out
