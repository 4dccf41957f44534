"""Distance-transform peaks too thick for one particle: touching particles merged by blur.

Blur can fill the gaps between touching dark particles so completely that neither the
contrast weighting nor the interstice rule of ``planner.table_difference`` leaves a saddle
between them (three touching dark candies on a realistic frame, development seed 115
near a wall). Their weighted distance transform (DT) is then one blob whose highest peak
sits at their junction, well above a single particle's core value, and whose ridges run
from there toward each particle's centre.

``split_thick`` looks around each peak thicker than ``SPLIT_THICK`` core radii (a single
particle's own peak is about one core radius, its size spread 10 %): on the circle
``ARM_RADII`` core radii around it (the distance from the junction of touching discs to
their centres, 2 / sqrt(3) radii) the DT stays high along each ridge and falls to nearly
0 beside a whole particle (its touching neighbours' bodies are only 0.15 radii deep
there). With two or more such ridges the peak is replaced by one particle per ridge,
where the ridge crosses that circle (on a filled blob the DT keeps rising toward the
junction, so a particle's centre is no peak of its own); a thick peak without ridges (a
large particle) is kept. ``planner.peaks.drop_junctions`` then drops any
ridge point that repeats a peak already found.

Pixel frame of the DT (u right, v down), pixels.
"""

from __future__ import annotations

import math

import numpy as np

SPLIT_THICK = 1.3
"""A peak above this many core radii is examined for ridges (TOO_THICK, 1.6, is no particle)."""
ARM_RADII = 2.0 / math.sqrt(3.0)
"""Radius of the circle searched for ridges, core radii."""
ARM_FLOOR = 0.75
"""A ridge keeps the DT above this many core radii on the circle."""
ANGLES = 48
"""Samples on the circle."""


def split_thick(
    centres: np.ndarray, values: np.ndarray, dt: np.ndarray, core_radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """The peaks with each thick one replaced by its ridges' tops (see the module notes).

    Args:
        centres: (k, 2) peak centres (u, v), pixels of ``dt``.
        values: (k,) their DT values.
        dt: float32 (H, W) weighted distance transform.
        core_radius: a single particle's typical DT peak value, pixels.

    Returns:
        ``(centres, values)``, the unchanged arrays when no peak is thick.
    """
    thick = np.flatnonzero(values > SPLIT_THICK * core_radius)
    if thick.size == 0:
        return centres, values
    keep = np.ones(values.size, bool)
    extra_c, extra_v = [], []
    for k in thick.tolist():
        tops = _ridge_tops(dt, centres[k], core_radius)
        if len(tops) < 2:
            continue
        keep[k] = False
        for point, value in tops:
            extra_c.append(point)
            extra_v.append(value)
    if keep.all():
        return centres, values
    return (
        np.vstack([centres[keep], np.array(extra_c).reshape(-1, 2)]),
        np.concatenate([values[keep], np.array(extra_v, dtype=values.dtype)]),
    )


def _ridge_tops(
    dt: np.ndarray, centre: np.ndarray, core_radius: float
) -> list[tuple[np.ndarray, float]]:
    """The particles (centre (2,), DT value) on the ridges around one thick peak: where
    each ridge crosses the circle (its angle refined by a parabola through the three
    samples around the ridge's highest)."""
    h, w = dt.shape
    step = 2.0 * math.pi / ANGLES
    angle = np.arange(ANGLES) * step
    reach = ARM_RADII * core_radius
    u = np.rint(centre[0] + reach * np.cos(angle)).astype(int)
    v = np.rint(centre[1] + reach * np.sin(angle)).astype(int)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    ring = np.zeros(ANGLES, np.float32)
    ring[inside] = dt[v[inside], u[inside]]
    # ridges: circular local maxima above the floor, at least an eighth of a turn apart
    half = ANGLES // 8
    high = ring >= ARM_FLOOR * core_radius
    window = np.stack([np.roll(ring, s) for s in range(-half, half + 1)])
    is_max = high & (ring >= window.max(axis=0))
    tops: list[tuple[np.ndarray, float]] = []
    taken: list[int] = []
    for a in np.flatnonzero(is_max)[np.argsort(-ring[is_max], kind="stable")].tolist():
        if any(min(abs(a - b), ANGLES - abs(a - b)) <= half for b in taken):
            continue  # a plateau's second sample
        taken.append(a)
        lo, mid, hi = (float(ring[(a + d) % ANGLES]) for d in (-1, 0, 1))
        bend = lo - 2.0 * mid + hi
        shift = 0.5 * (lo - hi) / bend if bend < 0 else 0.0
        t = (a + max(-0.5, min(0.5, shift))) * step
        point = np.array([centre[0] + reach * math.cos(t), centre[1] + reach * math.sin(t)])
        tops.append((point, mid))
    return tops
