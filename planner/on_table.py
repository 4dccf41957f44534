"""Which detected particles are on the table: table frame, the box dropped, the gate's edge.

A detected centre maps to the table frame through the calibration; those over the table
(within a margin) and not in the box are on the table. The gate's opening needs one more
rule. A straggler balanced on the table's edge there (its centre at most at the gate's x,
else it falls) shows half of its disc over the box, where the background is not the table:
the box's floor, or the candies already delivered, which touch it in the image. Its
distance-transform peak is then pulled toward the box (a delivered candy's disc or a darker
floor joins its blob), past the gate's x, and the straggler was taken for a delivered one.

The side of the disc over the table is not disturbed, so the gate rule measures from it: for
a centre found in the opening from one radius before the gate's x to ``GATE_ZONE_RADII``
radii beyond it, the table-side edge of its own blob is found along rays toward the table
(``edge_reach``: it stops where the mask ends or at the neck to a touching particle), and
the particle's x is that edge plus the mask's radius. A straggler (centre x <= gate x)
gives at most the gate's x, plus the edge's measurement error (a fraction of a pixel). A
delivered candy, below the table's top, is hidden by the table's edge wherever it would
appear over the table (in the plane of the centres the surface's edge is seen at the gate's
x minus x r / h, with the camera at height h: 1.7 mm for the twin's camera), so its blob
starts at that edge and gives at least the gate's x plus one radius minus that shift (4.8
mm for the twin); blur that spreads it a pixel or two onto the table does not close that
gap. A centre whose edge rule gives at most ``GATE_TOLERANCE_RADII`` radii (1.6 mm)
beyond the gate's x is a straggler on the table, at x = min(that, gate's x); one within a
radius of a particle already on the table is the same particle seen twice and is dropped.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from planner.calibration import CameraCalibration
from planner.workspace import Workspace

GATE_ZONE_RADII = 2.0
"""Centres up to this many radii beyond the gate's x (in the opening) get the gate rule."""
GATE_INNER_RADII = 1.0
"""... and from this many radii before it."""
MASK_RADII = (0.8, 1.0)
"""Bounds of the mask's radius as a share of the particle's, for the edge rule."""
DUP_RADII = 1.5
"""A peak past the gate this close to another particle's peak is the same particle (distinct
particles' peaks are at least 2 r apart; ``planner.peaks.drop_junctions`` keeps 1.5 r)."""
GATE_TOLERANCE_RADII = 0.25
"""A centre the edge rule puts at most this many radii past the gate's x is on the table."""
STEP_PX = 0.5
"""Step along a ray toward the table's side, pixels."""
RAY_OFFSET_PX = 1.0
"""Besides the ray from the centre, two parallel rays one pixel to either side (the next
rows: a particle's chord there is short of its radius by under 0.1 px at 5 px radii)."""
NECK_FRACTION = 0.8
"""A dip of the distance transform below this fraction of the highest value before it ..."""
NECK_RISE_PX = 1.0
"""... followed by a rise of this many pixels is the neck to a touching particle."""
EDGE_DT = 0.5
"""The mask's edge: where the distance transform (1 on a boundary pixel, 0 off the mask),
interpolated bilinearly along the ray, crosses the half pixel."""
CLOSE = np.ones((3, 3), np.uint8)


def edge_reach(dt: np.ndarray, start_px: np.ndarray, direction: np.ndarray, length_px: float,
               offset_px: float) -> float:  # fmt: skip
    """``edge_reaches`` for one start."""
    starts = np.asarray(start_px, float).reshape(1, 2)
    return float(edge_reaches(dt, starts, np.reshape(direction, (1, 2)), length_px, offset_px)[0])


def edge_reaches(dt: np.ndarray, starts_px: np.ndarray, directions: np.ndarray,
                 length_px: float, offset_px: float) -> np.ndarray:  # fmt: skip
    """Distances (m,) in pixels from each start along its direction to the particle's
    boundary: the median over three parallel rays (from the start and +-``offset_px``
    across the direction) of where the ray leaves the mask (``EDGE_DT``) or, first, crosses
    a neck into a touching particle (``necks``); a ray that starts off the mask reaches 0.
    The median keeps one ray through a speck or a hole from deciding.

    Args:
        dt: float32 (H, W) distance transform of the particle mask, pixels.
        starts_px: (m, 2) (u, v) the starts, pixels in ``dt``'s frame.
        directions: (m, 2) unit vectors in the image, pixels.
        length_px: longest distance looked at, pixels.
        offset_px: offset of the two side rays, pixels.
    """
    steps = np.arange(int(math.ceil(length_px / STEP_PX)) + 1) * STEP_PX
    across = np.column_stack([-directions[:, 1], directions[:, 0]])
    offsets = np.array([0.0, -offset_px, offset_px])
    # (m, 3, s, 2): start + offset * across + step * direction
    pts = (starts_px[:, None, None, :] + offsets[None, :, None, None] * across[:, None, None, :]
           + steps[None, None, :, None] * directions[:, None, None, :])  # fmt: skip
    flat = pts.reshape(-1, 1, 2).astype(np.float32)
    d = cv2.remap(dt, flat[:, :, 0], flat[:, :, 1], cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)  # fmt: skip
    d = d.reshape(-1, steps.size)  # one row per ray
    off = d < EDGE_DT
    n = np.where(off.any(axis=1), off.argmax(axis=1), steps.size)  # samples on the mask
    rows = np.arange(d.shape[0])
    last = np.maximum(n - 1, 0)
    nxt = np.minimum(n, steps.size - 1)
    a, b = d[rows, last], d[rows, nxt]
    frac = np.where((n < steps.size) & (a > b), (a - EDGE_DT) / np.maximum(a - b, 1e-6), 0.0)
    reach = steps[last] + STEP_PX * frac  # where the interpolated distance crosses the edge
    neck = necks(d, n)
    reach = np.where(neck >= 0, steps[np.maximum(neck, 0)], reach)
    reach = np.where(n > 0, reach, 0.0)
    return np.median(reach.reshape(-1, 3), axis=1)


def necks(d: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Per row of distance-transform samples along a ray (the first ``n`` on the mask), the
    index of the first neck, -1 for none: the lowest dip below ``NECK_FRACTION`` of the
    highest value before it, once a later sample rises ``NECK_RISE_PX`` above it (a convex
    particle's profile never dips and rises)."""
    k = np.arange(d.shape[1])
    on = k[None, :] < n[:, None]
    dip = on & (d < NECK_FRACTION * np.maximum.accumulate(d, axis=1))
    dipped = np.where(dip, d, np.inf)
    low = np.minimum.accumulate(dipped, axis=1)
    at = np.maximum.accumulate(np.where(dip & (dipped <= low), k[None, :], 0), axis=1)
    rise = on & (d > low + NECK_RISE_PX)
    first = np.where(rise.any(axis=1), rise.argmax(axis=1), -1)
    return np.where(first >= 0, at[np.arange(d.shape[0]), np.maximum(first, 0)], -1)


def centres_on_table(
    centres_px: np.ndarray,
    mask: np.ndarray,
    calibration: CameraCalibration,
    workspace: Workspace,
    margin_m: float = 0.0,
    radius_px: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The detected particles on the table: ``(xy, px)``, (n, 2) table frame (metres) and
    the pixels (u, v) they were detected at.

    Args:
        centres_px: (m, 2) detected centres, pixels (as seen: the calibration undistorts).
        mask: uint8 (H, W) the detection's particle mask.
        calibration: the camera's calibration.
        workspace: the cell (table, gate, box, particle radius).
        margin_m: ``Workspace.on_table``'s margin (negative: beyond the edges).
        radius_px: the particles' radius in the mask, pixels (the detection's; a shaded
            sphere's mask is a little smaller than its outline); None: the workspace's.
    """
    centres_px = np.asarray(centres_px, float).reshape(-1, 2)
    if centres_px.shape[0] == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    xy = calibration.to_table(centres_px)
    keep = workspace.on_table(xy, margin_m=margin_m) & ~workspace.in_box(xy)
    r, gx = workspace.particle_radius_m, workspace.gate_x
    opening = np.abs(xy[:, 1] - workspace.gate[1]) <= workspace.gate_opening_m / 2
    x = xy[:, 0]
    zone = opening & (x > gx - GATE_INNER_RADII * r) & (x <= gx + GATE_ZONE_RADII * r)
    keep &= ~zone
    out_xy, out_px = [xy[keep]], [centres_px[keep]]
    order = np.flatnonzero(zone)
    zone = order[np.argsort(x[order])]  # the table's side first: duplicates come after
    if zone.size == 0:
        return xy[keep], centres_px[keep]
    c = xy[zone]
    ends = calibration.to_image(np.vstack([c, c - np.array([r, 0.0])]))
    toward = ends[zone.size :] - ends[: zone.size]  # toward the table's side, one radius
    r_px = np.maximum(np.linalg.norm(toward, axis=1), 1e-9)
    toward /= r_px[:, None]
    # a centre past the tolerance needs its blob one radius toward the table (a pulled
    # straggler's own disc is there; a delivered candy's blob, e.g. the box's floor seen
    # through a realistic camera, ends at the table's edge): one pixel tells, before the rays
    probe = np.rint(centres_px[zone] + r_px[:, None] * toward).astype(int)
    h, w = mask.shape
    inside = (probe[:, 0] >= 0) & (probe[:, 0] < w) & (probe[:, 1] >= 0) & (probe[:, 1] < h)
    probe_on = np.zeros(zone.size, bool)
    probe_on[inside] = mask[probe[inside, 1], probe[inside, 0]] > 0
    near = probe_on | (x[zone] <= gx + GATE_TOLERANCE_RADII * r)
    if not near.any():
        return xy[keep], centres_px[keep]
    zone, toward, r_px = zone[near], toward[near], r_px[near]
    length = (GATE_ZONE_RADII + 1.5) * float(r_px.max())  # past a pulled peak's own disc
    dt, origin = _local_dt(mask, centres_px[zone], int(math.ceil(length + RAY_OFFSET_PX)) + 2)
    reach = edge_reaches(dt, centres_px[zone] - origin, toward, length, RAY_OFFSET_PX)
    edge = calibration.to_table(centres_px[zone] + reach[:, None] * toward)
    # the mask's radius, metres: the detection's (a shaded sphere's mask is a little smaller
    # than its outline), within MASK_RADII of the particle's (with few particles left the
    # detection's area-based radius also holds whatever else its mask holds)
    share = 1.0 if radius_px is None else np.clip(radius_px / r_px, *MASK_RADII)
    seen_r = r * share
    edge_x = edge[:, 0] + seen_r
    # a delivered particle's blob starts at the table's edge: beyond the tolerance
    on = (reach > 0) & (edge_x <= gx + GATE_TOLERANCE_RADII * r)
    raw = [xy[keep]]  # detected positions of the particles on the table, for the duplicates
    for i, ex, ok in zip(zone, edge_x, on, strict=True):
        if not ok:
            continue
        if xy[i, 0] <= gx:  # a peak of its own over the table; x from the edge unless the
            # rays ran on into a touching neighbour (then as detected)
            x_i = float(ex) if abs(float(ex) - xy[i, 0]) <= r else float(xy[i, 0])
            p = np.array([min(x_i, gx), xy[i, 1]])
        else:  # pulled past the gate: its x from the edge; a duplicate of a particle's peak?
            near = np.vstack(raw)
            if (
                near.shape[0]
                and float(np.min(np.linalg.norm(near - xy[i], axis=1))) < DUP_RADII * r
            ):
                continue
            p = np.array([min(float(ex), gx), xy[i, 1]])
        raw.append(xy[i][None, :])
        out_xy.append(p[None, :])
        out_px.append(centres_px[i][None, :])
    return np.vstack(out_xy), np.vstack(out_px)


def _local_dt(mask: np.ndarray, starts_px: np.ndarray, pad: int) -> tuple[np.ndarray, np.ndarray]:
    """``(dt, origin)``: the distance transform of the mask (closed by 3x3, so one-pixel
    holes do not look like necks) over the box ``pad`` pixels around ``starts_px``, and its
    top-left pixel (u, v)."""
    h, w = mask.shape
    u0 = max(0, int(np.floor(starts_px[:, 0].min())) - pad)
    v0 = max(0, int(np.floor(starts_px[:, 1].min())) - pad)
    u1 = min(w, int(np.ceil(starts_px[:, 0].max())) + pad + 1)
    v1 = min(h, int(np.ceil(starts_px[:, 1].max())) + pad + 1)
    piece = cv2.morphologyEx(mask[v0:v1, u0:u1], cv2.MORPH_CLOSE, CLOSE)
    dt = cv2.distanceTransform(piece, cv2.DIST_L2, cv2.DIST_MASK_5)
    return dt, np.array([u0, v0], float)
