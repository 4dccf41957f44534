"""Batched scenes: many sim states (particle centres + radius) analysed in one vectorised pass.

``scenes_from_particles(states, radii)`` returns, for every state, the same ``Scene`` as
``planner.scene.scene_from_particles`` (same groups in the same order, same contours, Fourier
coefficients, areas and cohesion up to floating-point rounding), but does the numpy/OpenCV
work once for the whole batch instead of once per scene:

1. Validation of every scene up front (``planner.batch.layout``): an invalid scene raises
   ``InvalidScene`` naming its index before any work is done.
2. Raster geometry (origin, pixel size, tile size: ``outline.outlines_from_particles``'s
   rules) for all scenes at once (``layout``), then the discs of all scenes drawn into ONE
   mosaic canvas, each scene in its own tile (``planner.batch.mosaic``): the closing,
   connected components and findContours run once for the whole mosaic and give each tile
   exactly what its own raster would.
3. Grouping is ``outline.outline_groups``'s, by the same functions
   (``planner.outline_raster``): the closed raster's components, plus thin bridges for
   linked pairs (gap < one diameter) the closing leaves apart. The raster, not the link
   graph, decides membership there (at a gap of about 2 r the digital closing may join what
   the exact rule keeps apart), so the batch does the same. The pairwise links of all
   scenes come from one vectorised pass over padded per-scene arrays
   (``links.link_pairs_batch``); the Kruskal order of the (rare) bridges is sequential by
   nature and stays a loop.
4. Fourier fits of all groups at once (``planner.batch.fit``): every outline resampled by
   arc length to the same M points, one (G, M) complex array, one ``np.fft.fft`` call, with
   ``fourier.fit_fourier``'s normalisation and start-point rule (c_1 real and positive).
5. Cohesion of all groups at once (``fit``; ``cohesion.cohesion_from_fourier``'s
   definition: the Fourier curve sampled uniformly along its own arc length, one batched
   inverse FFT).

Groups the vectorised fit does not cover (an outline with repeated points to drop, or a
curve with no area, which ``scene.make_group`` answers from the polygon) go through
``scene.make_group`` itself. The mosaic is split into several canvases only when scenes
have different pixel radii (a scene wider than 4096 px at r / 8 is rasterised coarser) or
when it would exceed ``CANVAS_PIXELS``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from planner.batch.fit import fit_class, needs_cleaning
from planner.batch.layout import InvalidScene as InvalidScene  # re-exported
from planner.batch.layout import SceneBatch, validate_batch
from planner.batch.mosaic import MosaicOutline, outline_canvas
from planner.errors import PlannerError
from planner.fourier import shoelace_area
from planner.links import link_pairs_batch as link_pairs_batch  # re-exported (was defined here)
from planner.scene import Group, Scene, make_group

CANVAS_PIXELS = 1 << 24
"""Largest mosaic canvas in pixels (a single bigger tile still gets its own canvas)."""


def _canvases(batch: SceneBatch) -> list[np.ndarray]:
    """Scene indices per canvas: same pixel radius, at most CANVAS_PIXELS (or one tile)."""
    out: list[np.ndarray] = []
    px_count = batch.size[:, 0] * batch.size[:, 1]
    for r_px in np.unique(batch.radius_px):
        members = np.nonzero(batch.radius_px == r_px)[0]
        current: list[int] = []
        total = 0
        for k in members:
            if current and total + px_count[k] > CANVAS_PIXELS:
                out.append(np.array(current))
                current, total = [], 0
            current.append(int(k))
            total += int(px_count[k])
        out.append(np.array(current))
    return out


def scenes_from_particles(
    states: Sequence[object],
    radius: object,
    harmonics: object = 5,
    samples: object = 64,
    min_particles: int = 3,
) -> list[Scene]:
    """Scenes of many sim states at once; ``[scene_from_particles(s, r, ...) for s in states]``.

    Args:
        states: S particle-centre arrays (n_k, 2), metres, table frame.
        radius: particle radius in metres, one for all scenes or S values.
        harmonics: Fourier harmonics N (1..64), one for all scenes or S values.
        samples: contour points for the cohesion metric (3..100000), one or S values.
        min_particles: fewer particles than this in a scene raise (default 3).

    Returns:
        S scenes in the order given (table frame, groups largest first).

    Raises:
        InvalidInput: no scenes, a per-scene list of the wrong length, bad ``min_particles``.
        InvalidScene: a scene fails a check of ``scene_from_particles`` (bad shape, NaN/inf,
            radius, options, too few particles); ``index`` names it, ``error`` is its error.
    """
    batch = validate_batch(states, radius, harmonics, samples, min_particles, 8.0)
    count = batch.radius.size
    pairs = link_pairs_batch(batch.px, batch.bounds, batch.radius_px)
    pair_scene = batch.scene_of[pairs[:, 0]] if pairs.size else np.zeros(0, dtype=int)
    outlines: dict[int, list[MosaicOutline]] = {}
    for scenes in _canvases(batch):
        keep = np.isin(pair_scene, scenes)
        outlines.update(outline_canvas(batch, scenes, pairs[keep]))
    # every group of every scene: contour in metres (origin + pixels * resolution), CCW
    entries = []
    for k in range(count):
        pts = batch.points[batch.bounds[k] : batch.bounds[k + 1]]
        disc = math.pi * float(batch.radius[k]) ** 2
        for o in outlines[k]:
            contour = batch.origin[k] + o.polygon * batch.resolution[k]
            if not shoelace_area(contour) > 0:  # scene.make_group's orientation rule
                contour = contour[::-1].copy()
            entries.append((k, pts[o.members], contour, o.members.size * disc))
    fitted: list[Group | None] = [None] * len(entries)
    classes: dict[tuple[int, int], list[int]] = {}
    odd = needs_cleaning([e[2] for e in entries])
    for e, (k, _, _, _) in enumerate(entries):
        if not odd[e]:
            classes.setdefault((int(batch.harmonics[k]), int(batch.samples[k])), []).append(e)
    for (h, n), members in classes.items():
        alpha = np.array([entries[e][3] for e in members])
        for e, fit in zip(
            members, fit_class([entries[e][2] for e in members], alpha, h, n), strict=True
        ):
            if fit is None:
                continue
            k, particles, contour, occ = entries[e]
            fc, area, centroid, cohesion = fit
            fitted[e] = Group(
                particles, float(batch.radius[k]), contour, fc, area, occ, centroid, cohesion, n
            )
    groups: list[list[Group]] = [[] for _ in range(count)]
    for e, (k, particles, contour, occ) in enumerate(entries):
        group = fitted[e]
        if group is None:  # repeated points or a curve without area: the single-scene path
            try:
                r = float(batch.radius[k])
                group = make_group(
                    particles, r, contour, occ, int(batch.harmonics[k]), int(batch.samples[k])
                )
            except PlannerError as exc:
                raise InvalidScene(k, exc) from exc
        groups[k].append(group)
    return [
        Scene(groups=tuple(groups[k]), particle_radius=float(batch.radius[k]), frame="table")
        for k in range(count)
    ]
