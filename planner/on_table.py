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
    """Distance (pixels) from ``start_px`` along ``direction`` to the particle's boundary:
    the median over three parallel rays (from the start and +-``offset_px`` across the
    direction) of where the ray leaves the mask (``EDGE_DT``) or, first, crosses a neck
    into a touching particle (``_neck``); a ray that starts off the mask reaches 0. The
    median keeps one ray through a speck or a hole from deciding.

    Args:
        dt: float32 (H, W) distance transform of the particle mask, pixels.
        start_px: (2,) (u, v) the start, pixels in ``dt``'s frame.
        direction: (2,) unit vector in the image, pixels.
        length_px: longest distance looked at, pixels.
        offset_px: offset of the two side rays, pixels.
    """
    steps = np.arange(int(math.ceil(length_px / STEP_PX)) + 1) * STEP_PX
    across = np.array([-direction[1], direction[0]])
    reaches = []
    for off in (0.0, -offset_px, offset_px):
        pts = (start_px + off * across + steps[:, None] * direction).astype(np.float32)
        d = cv2.remap(dt, pts[:, :1], pts[:, 1:], cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)[:, 0]  # fmt: skip
        if d[0] < EDGE_DT:
            reaches.append(0.0)
            continue
        out = np.flatnonzero(d < EDGE_DT)
        n = int(out[0]) if out.size else d.size  # samples on the mask
        reach = float(steps[n - 1])
        if n < d.size:  # where the interpolated distance crosses the pixels' edge
            reach += STEP_PX * float((d[n - 1] - EDGE_DT) / (d[n - 1] - d[n]))
        neck = _neck(d[:n])
        reaches.append(reach if neck is None else float(steps[neck]))
    return float(np.median(reaches))


def _neck(d: np.ndarray) -> int | None:
    """Index of the first neck along a ray's distance-transform samples: the lowest point
    of a dip below ``NECK_FRACTION`` of the highest value before it, once the samples rise
    ``NECK_RISE_PX`` above it again (a convex particle's profile never dips and rises)."""
    peak = low = float(d[0])
    low_i = 0
    for k in range(1, d.size):
        v = float(d[k])
        if v > low + NECK_RISE_PX and low < NECK_FRACTION * peak:
            return low_i
        if v > peak:
            peak = low = v
            low_i = k
        elif v < low:
            low, low_i = v, k
    return None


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
    kept = xy[keep]
    order = np.flatnonzero(zone)
    zone = order[np.argsort(x[order])]  # the table's side first: duplicates come after
    if zone.size == 0:
        return xy[keep], centres_px[keep]
    dt, origin, _ = _local_dt(mask, centres_px[zone], calibration, r)
    for i in zone:
        c = xy[i]
        ends = calibration.to_image(np.array([c, c - np.array([r, 0.0])]))
        d = ends[1] - ends[0]
        r_px = float(np.linalg.norm(d))
        if r_px <= 0:
            continue
        d = d / r_px
        reach = edge_reach(dt, centres_px[i] - origin, d, (GATE_ZONE_RADII + 1.5) * r_px,
                           RAY_OFFSET_PX)  # fmt: skip
        if reach <= 0:
            continue
        edge = calibration.to_table((centres_px[i] + reach * d)[None, :])[0]
        seen_r = r if radius_px is None else r * radius_px / r_px  # the mask's radius, m
        edge_x = float(edge[0]) + seen_r
        if edge_x > gx + GATE_TOLERANCE_RADII * r:
            continue  # a delivered particle's blob, starting at the table's edge
        p = np.array([min(edge_x, gx), c[1]])
        if kept.shape[0] and float(np.min(np.linalg.norm(kept - p, axis=1))) < r:
            continue  # the same particle as one already on the table
        kept = np.vstack([kept, p])
        out_xy.append(p[None, :])
        out_px.append(centres_px[i][None, :])
    return np.vstack(out_xy), np.vstack(out_px)


def _local_dt(
    mask: np.ndarray, starts_px: np.ndarray, calibration: CameraCalibration, r: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """``(dt, origin, r_px)``: the distance transform of the mask (closed by 3x3, so
    one-pixel holes do not look like necks) over the box around ``starts_px`` that the rays
    can reach, its top-left pixel (u, v), and the particle radius in pixels there."""
    xy = calibration.to_table(starts_px)
    ends = calibration.to_image(np.vstack([xy, xy + np.array([r, 0.0])]))
    r_px = float(np.max(np.linalg.norm(ends[len(xy) :] - ends[: len(xy)], axis=1)))
    pad = int(math.ceil((GATE_ZONE_RADII + 2.5) * r_px)) + 2
    h, w = mask.shape
    u0 = max(0, int(np.floor(starts_px[:, 0].min())) - pad)
    v0 = max(0, int(np.floor(starts_px[:, 1].min())) - pad)
    u1 = min(w, int(np.ceil(starts_px[:, 0].max())) + pad + 1)
    v1 = min(h, int(np.ceil(starts_px[:, 1].max())) + pad + 1)
    piece = cv2.morphologyEx(mask[v0:v1, u0:u1], cv2.MORPH_CLOSE, CLOSE)
    dt = cv2.distanceTransform(piece, cv2.DIST_L2, cv2.DIST_MASK_5)
    return dt, np.array([u0, v0], float), r_px
