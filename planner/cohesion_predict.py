"""Predicted cohesion of the pile after a herd stroke: a snowplough model of the crossbar.

Table frame, metres. The crossbar (length ``tool_length_m``, square to the direction of
travel, centred on the tooltip) slides along a straight segment ``a -> b``. In the segment's
frame, ``s`` along the travel from ``a`` and ``t`` across it, a particle is in the bar's
swath when ``|t| <= tool_length_m / 2`` and ``s >= -radius`` (touching or ahead of the bar's
start). The swath is cut into lanes one particle diameter wide across the bar; in each lane
the particles, taken in order of ``s``, are pushed forward like a queue: the first may not
lie behind ``L + radius`` (in contact with the bar's face at the segment's end, ``L`` the
segment's length), and each next one may not lie nearer than ``row_m`` ahead of the one
before it (one hexagonal row, ``sqrt(3) * radius``). Particles outside the swath stay put.

The model ignores the sideways flow of a pile round the bar's ends and any friction: it
only ranks candidate strokes by the shape they leave (a stroke that flattens one side of
the pile, or leaves a tail behind, scores lower), it is not a physics prediction.
"""

from __future__ import annotations

import math

import numpy as np

from planner.errors import InvalidInput, NoParticlesFound
from planner.geometry import as_points
from planner.scene import scene_from_particles

ROW_FACTOR = math.sqrt(3.0)
"""Row pitch of a hexagonally packed pile, in particle radii."""

PREDICT_PIXELS_PER_RADIUS = 4.0
"""Raster resolution of the predicted pile's outline (coarser than the loop's 6: a ranking)."""


def sweep_particles(
    particles: object, segment: object, tool_length_m: float, radius_m: float
) -> np.ndarray:
    """The particle centres after the crossbar swept ``segment`` (module docstring).

    Args:
        particles: (n, 2) centres, table frame, metres (n >= 1).
        segment: (2, 2) the tooltip's start and end, table frame, metres.
        tool_length_m: crossbar length, > 0.
        radius_m: particle radius, > 0.

    Returns:
        (n, 2) new centres, in the input order.

    Raises:
        InvalidInput: bad shapes, NaN/inf, non-positive lengths or a zero-length segment.
    """
    pts = as_points(particles, "particles", min_points=1)
    seg = as_points(segment, "segment", min_points=2)
    if seg.shape[0] != 2:
        raise InvalidInput(f"segment must be 2 points, got {seg.shape[0]}")
    for name, v in (("tool_length_m", tool_length_m), ("radius_m", radius_m)):
        if not (math.isfinite(v) and v > 0):
            raise InvalidInput(f"{name} must be a positive length in metres, got {v!r}")
    d = seg[1] - seg[0]
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        raise InvalidInput("segment has zero length")
    u = d / length
    n = np.array([-u[1], u[0]])
    rel = pts - seg[0]
    s = rel @ u
    t = rel @ n
    half = tool_length_m / 2
    swath = (np.abs(t) <= half) & (s >= -radius_m)
    new_s = s.copy()
    lane = np.floor((t + half) / (2 * radius_m)).astype(int)
    row = ROW_FACTOR * radius_m
    for k in np.unique(lane[swath]):
        idx = np.flatnonzero(swath & (lane == k))
        front = length + radius_m
        for i in idx[np.argsort(s[idx], kind="stable")]:
            new_s[i] = max(s[i], front)
            front = new_s[i] + row
    out = pts + np.outer(new_s - s, u)
    return out


def predicted_cohesiveness(
    particles: object,
    segment: object,
    tool_length_m: float,
    radius_m: float,
    harmonics: int = 5,
) -> float:
    """Cohesiveness of the largest group after :func:`sweep_particles` (fraction in [0, 1]).

    The group is found and measured as in a sim-state scene (``scene_from_particles``) on a
    raster of ``PREDICT_PIXELS_PER_RADIUS`` pixels per radius.

    Raises:
        InvalidInput: as :func:`sweep_particles`.
        NoParticlesFound: fewer than 3 particles.
    """
    moved = sweep_particles(particles, segment, tool_length_m, radius_m)
    if moved.shape[0] < 3:
        raise NoParticlesFound("need at least 3 particles to measure a pile")
    scene = scene_from_particles(
        moved, radius_m, harmonics=harmonics, pixels_per_radius=PREDICT_PIXELS_PER_RADIUS
    )
    return float(scene.main_group.cohesion.cohesiveness)
