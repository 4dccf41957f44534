"""Batched scenes: many sim states (particle centres + radius) analysed in one vectorised pass.

``scenes_from_particles(states, radii)`` returns, for every state, the same ``Scene`` as
``planner.scene.scene_from_particles`` (same groups in the same order, same contours, Fourier
coefficients, areas and cohesion up to floating-point rounding), but does the numpy/OpenCV
work once for the whole batch instead of once per scene:

1. Validation of every scene up front: an invalid scene raises ``InvalidScene`` naming its
   index before any work is done.
2. Raster geometry (origin, pixel size, tile size: ``outline.outlines_from_particles``'s
   rules) for all scenes at once, then the discs of all scenes drawn into ONE mosaic canvas,
   each scene in its own tile at an integer pixel offset. Each tile keeps the margin of
   ``outline.rasterise_discs`` (3 r + 4 px around the discs) and the closing reaches only 2 r
   from a centre, so tiles can abut: the closing, connected components and findContours run
   once for the whole mosaic and give each tile exactly what its own raster would. Every
   rounding step (``floor``/``rint`` of pixel positions, float32 for Douglas-Peucker) is
   taken in tile coordinates and only then shifted, as the single-scene path takes it.
3. Grouping is ``outline.outline_groups``'s: the closed raster's components, plus thin
   bridges for linked pairs (gap < one diameter) the closing leaves apart. The raster, not
   the link graph, decides membership there (at a gap of about 2 r the digital closing may
   join what the exact rule keeps apart), so the batch does the same. The pairwise links of
   all scenes come from one vectorised pass over padded per-scene arrays; the Kruskal order
   of the (rare) bridges is sequential by nature and stays a loop.
4. Fourier fits of all groups at once: every outline resampled by arc length to the same
   M points, one (G, M) complex array, one ``np.fft.fft`` call, with
   ``fourier.fit_fourier``'s normalisation and start-point rule (c_1 real and positive).
5. Cohesion of all groups at once (``cohesion.cohesion_from_fourier``'s definition: the
   Fourier curve sampled uniformly along its own arc length, one batched inverse FFT).

Groups the vectorised fit does not cover (an outline with repeated points to drop, or a
curve with no area, which ``scene.make_group`` answers from the polygon) go through
``scene.make_group`` itself. The mosaic is split into several canvases only when scenes
have different pixel radii (a scene wider than 4096 px at r / 8 is rasterised coarser) or
when it would exceed ``CANVAS_PIXELS``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from planner.cohesion import Cohesion
from planner.errors import InvalidInput, PlannerError
from planner.fourier import FourierContour, check_harmonics, check_samples, shoelace_area
from planner.links import link_pairs_batch as link_pairs_batch  # re-exported (was defined here)
from planner.outline import check_centres, check_radius, close_disc
from planner.outline_raster import (
    bridge,
    edges,
    group_contours,
    hole_contour,
    labels_under,
    polygons,
    rank,
)
from planner.scene import Group, Scene, make_group

log = logging.getLogger(__name__)

CANVAS_PIXELS = 1 << 24
"""Largest mosaic canvas in pixels (a single bigger tile still gets its own canvas)."""


class InvalidScene(PlannerError):
    """One scene of a batch is invalid.

    Attributes:
        index: position of the scene in the batch (0-based).
        error: the planner's error for that scene alone (also the ``__cause__``).
    """

    def __init__(self, index: int, error: PlannerError) -> None:
        super().__init__(f"scene {index}: {error}")
        self.index = index
        self.error = error


@dataclass(frozen=True, eq=False)
class _Batch:
    """Validated scenes, concatenated: S scenes, P particles in all.

    Attributes:
        points: (P, 2) centres, metres, table frame; scene k is ``points[bounds[k]:bounds[k+1]]``.
        bounds: int (S + 1,) offsets of the scenes in ``points``.
        radius: (S,) particle radius per scene, metres.
        harmonics, samples: int (S,) per-scene options.
        resolution: (S,) raster pixel size per scene, metres.
        origin: (S, 2) table position of pixel (0, 0) of each scene's tile, metres.
        size: int (S, 2) tile width and height, pixels.
        radius_px: (S,) particle radius in pixels.
        px: (P, 2) centres in their tile's pixel coordinates (u, v).
    """

    points: np.ndarray
    bounds: np.ndarray
    radius: np.ndarray
    harmonics: np.ndarray
    samples: np.ndarray
    resolution: np.ndarray
    origin: np.ndarray
    size: np.ndarray
    radius_px: np.ndarray
    px: np.ndarray

    @property
    def scene_of(self) -> np.ndarray:
        """int (P,): the scene each particle belongs to."""
        return np.repeat(np.arange(self.radius.size), np.diff(self.bounds))


def _per_scene(value: object, count: int, name: str) -> list[object]:
    if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str | bytes):
        values = list(value)
        if len(values) != count:
            raise InvalidInput(f"{name} must be one value or {count} values, got {len(values)}")
        return values
    return [value] * count


def _validate(
    states: Sequence[object],
    radius: object,
    harmonics: object,
    samples: object,
    min_particles: int,
    pixels_per_radius: float,
) -> _Batch:
    """Check every scene (the single-scene checks, in its order) and lay out the rasters."""
    if isinstance(min_particles, bool) or not isinstance(min_particles, int) or min_particles < 1:
        raise InvalidInput(f"min_particles must be an integer >= 1, got {min_particles!r}")
    count = len(states)
    if count == 0:
        raise InvalidInput("a batch needs at least one scene, got none")
    radii, hs, ns = (
        _per_scene(radius, count, "radius"),
        _per_scene(harmonics, count, "harmonics"),
        _per_scene(samples, count, "samples"),
    )
    pts, r, h, n = [], np.empty(count), np.empty(count, int), np.empty(count, int)
    for k in range(count):
        try:
            h[k], n[k] = check_harmonics(hs[k]), check_samples(ns[k])
            pts.append(check_centres(states[k], min_particles))
            r[k] = check_radius(radii[k])
        except PlannerError as exc:
            raise InvalidScene(k, exc) from exc
    sizes = np.array([p.shape[0] for p in pts])
    bounds = np.concatenate([[0], np.cumsum(sizes)])
    points = np.concatenate(pts)
    lo = np.minimum.reduceat(points, bounds[:-1], axis=0)
    hi = np.maximum.reduceat(points, bounds[:-1], axis=0)
    # outline.outlines_from_particles and rasterise_discs, for every scene at once
    extent = np.max(hi - lo, axis=1) + 8.0 * r
    res = np.maximum(r / pixels_per_radius, extent / 4096.0)
    margin = 3.0 * r + 4.0 * res
    origin = np.floor((lo - margin[:, None]) / res[:, None]) * res[:, None]
    size = np.ceil((hi + margin[:, None] - origin) / res[:, None]).astype(int) + 1
    r_px = r / res
    for bad in np.nonzero(~(r_px >= 1.0))[0]:
        err = InvalidInput(f"radius_px must be at least 1 pixel, got {r_px[bad]}")
        raise InvalidScene(int(bad), err)
    scene_of = np.repeat(np.arange(count), sizes)
    px = (points - origin[scene_of]) / res[scene_of, None]
    return _Batch(points, bounds, r, h, n, res, origin, size, r_px, px)


def _pack(size: np.ndarray, members: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Shelf-pack tiles (width, height) into a canvas; returns (offsets (k, 2), W, H)."""
    area = int(np.sum(size[members, 0] * size[members, 1]))
    width = max(int(size[members, 0].max()), int(math.ceil(math.sqrt(area))))
    offsets = np.zeros((members.size, 2), dtype=int)
    x = y = shelf = 0
    for k in np.argsort(-size[members, 1], kind="stable"):
        w, h = int(size[members[k], 0]), int(size[members[k], 1])
        if x > 0 and x + w > width:
            x, y, shelf = 0, y + shelf, 0
        offsets[k] = (x, y)
        x, shelf = x + w, max(shelf, h)
    return offsets, width, y + shelf


def _canvases(batch: _Batch) -> list[np.ndarray]:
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


@dataclass(frozen=True, eq=False)
class _Outline:
    """One group's outline: polygon in tile pixels, members (scene-local), occupied pixels."""

    polygon: np.ndarray
    members: np.ndarray
    occupied_px: float


def _outline_canvas(
    batch: _Batch, scenes: np.ndarray, pairs: np.ndarray
) -> dict[int, list[_Outline]]:
    """``outline.outline_groups`` for the scenes of one canvas, on one mosaic raster."""
    offsets, width, height = _pack(batch.size, scenes)
    tile_of = np.full(batch.radius.size, -1)
    tile_of[scenes] = np.arange(scenes.size)
    r_px = float(batch.radius_px[scenes[0]])
    sel = np.concatenate([np.arange(batch.bounds[k], batch.bounds[k + 1]) for k in scenes])
    scene_of = batch.scene_of[sel]
    px = batch.px[sel]
    shift = offsets[tile_of[scene_of]]  # (n, 2) integer tile offset of each particle
    # rasterise_discs: a pixel is set when its centre is within r of a disc centre. The
    # squared offsets per axis are exact differences (Sterbenz: px >= 3 r + 4 >= 7), so
    # (du - frac)^2 + (dv - frac)^2 is bit for bit rasterise_discs's (u - px)^2 + (v - py)^2.
    reach = int(math.ceil(r_px)) + 1
    off = np.arange(-reach, reach + 1)
    base = np.floor(px).astype(np.int64)
    frac = px - base
    ax = (off[None, :] - frac[:, 0, None]) ** 2  # (n, 2 reach + 1), along u
    ay = (off[None, :] - frac[:, 1, None]) ** 2  # along v
    inside = ay[:, :, None] + ax[:, None, :] <= r_px * r_px  # (n, v, u)
    corner = (base[:, 1] + shift[:, 1]) * width + base[:, 0] + shift[:, 0]
    stamp = (off[:, None] * width + off[None, :]).ravel()
    flat = (corner[:, None] + stamp[None, :]).reshape(inside.shape)
    mask = np.zeros((height, width), dtype=np.uint8)
    mask.reshape(-1)[flat[inside]] = 255
    closed = close_disc(mask, r_px)
    count, labels = cv2.connectedComponents(closed, connectivity=8)
    pixels = np.rint(px).astype(int) + shift  # rounded in tile coordinates, then shifted
    lab = labels_under(labels, pixels, r_px)
    local = np.full(batch.points.shape[0], -1)
    local[sel] = np.arange(sel.size)
    root = bridge(closed, lab, local[pairs], px, r_px, count, scene_of, shift)
    group = root[lab]
    label_tile = np.full(count, -1)
    label_tile[group] = tile_of[scene_of]
    occupied = _occupied_for_ties(
        mask, labels, root, group, label_tile, pixels[:, 0], pixels[:, 1], r_px
    )
    wanted = {int(x) for x in np.unique(group) if x > 0}
    found = group_contours(closed, labels, root, wanted)
    contours = {label: raw - offsets[label_tile[label]] for label, raw in found.items()}
    for label in wanted - contours.keys():  # a group inside another group's hole
        ox, oy = (int(x) for x in offsets[label_tile[label]])
        w, h = (int(x) for x in batch.size[scenes[label_tile[label]]])
        tile = labels[oy : oy + h, ox : ox + w]
        contours[label] = hole_contour(tile, np.nonzero(root == label)[0])  # tile coordinates
    order = sorted(wanted)
    shapes = polygons(edges([contours[label] for label in order], (0, 0)), 0.25)
    keys = np.array(order)
    size = np.bincount(group, minlength=count)[keys]
    ranked = rank(size, occupied[keys], shapes, label_tile[keys])
    result: dict[int, list[_Outline]] = {int(k): [] for k in scenes}
    local_index = sel - batch.bounds[scene_of]
    for g in ranked.tolist():
        label = order[g]
        k = int(scenes[label_tile[label]])
        result[k].append(_Outline(shapes[g], local_index[group == label], float(occupied[label])))
    return result


def _occupied_for_ties(
    mask: np.ndarray,
    labels: np.ndarray,
    root: np.ndarray,
    group: np.ndarray,
    label_tile: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    r_px: float,
) -> np.ndarray:
    """Mask pixels per group (``outline_groups``'s ``occupied``), counted only where the
    sort needs them: groups whose particle count ties with another group of their tile.
    Each group's pixels lie within r of its centres (u, v: rounded mosaic pixels)."""
    occupied = np.zeros(root.size)
    labs, sizes = np.unique(group, return_counts=True)
    keys = label_tile[labs] * (group.size + 1) + sizes
    _, first, seen = np.unique(keys, return_index=True, return_counts=True)
    tied = labs[np.isin(keys, keys[first[seen > 1]])]
    if tied.size > 16:  # many small groups of equal size: one pass over the whole canvas
        return np.bincount(root[labels[mask > 0]], minlength=root.size).astype(float)
    reach = int(math.ceil(r_px)) + 2
    for label in tied:
        on = group == label
        u0, v0 = max(0, int(u[on].min()) - reach), max(0, int(v[on].min()) - reach)
        u1, v1 = int(u[on].max()) + reach + 1, int(v[on].max()) + reach + 1
        comps = np.isin(labels[v0:v1, u0:u1], np.nonzero(root == label)[0])
        occupied[label] = np.count_nonzero(mask[v0:v1, u0:u1][comps])
    return occupied


def _interp_rows(t: np.ndarray, s: list[np.ndarray], values: list[np.ndarray]) -> np.ndarray:
    """Row-wise ``np.interp`` in one call: rows of t (G, M) in [0, 1], s[g] increasing from 0
    to 1; offsetting row g by 2 g makes the concatenated abscissae one increasing array."""
    shift = 2.0 * np.arange(len(s))
    xp = np.concatenate([sg + 2.0 * g for g, sg in enumerate(s)])
    fp = np.concatenate(values)
    return np.interp(t + shift[:, None], xp, fp)


def _resample(polygons: list[np.ndarray], count: int) -> np.ndarray:
    """``fourier.resample_closed`` of every polygon at ``count`` points: complex (G, count)."""
    closed = [np.concatenate([p, p[:1]]) for p in polygons]
    s = []
    for c in closed:
        step = np.diff(c, axis=0)
        acc = np.zeros(c.shape[0])
        np.cumsum(np.hypot(step[:, 0], step[:, 1]), out=acc[1:])
        s.append(acc / acc[-1])
    t = np.broadcast_to(np.arange(count) / count, (len(polygons), count))
    z = [c[:, 0] + 1j * c[:, 1] for c in closed]
    return _interp_rows(t, s, [v.real for v in z]) + 1j * _interp_rows(t, s, [v.imag for v in z])


def _needs_cleaning(outlines: list[np.ndarray]) -> np.ndarray:
    """bool (G,): where ``fourier.fit_fourier`` would change a (CCW) outline or refuse it
    (repeated consecutive points to drop, fewer than 3 points, almost no enclosed area)."""
    lengths = np.array([o.shape[0] for o in outlines])
    starts = np.cumsum(lengths) - lengths
    pts = np.concatenate(outlines)
    prev = np.arange(pts.shape[0]) - 1
    prev[starts] = starts + lengths - 1  # the step into each first point is from its last
    step = np.abs(pts - pts[prev]).max(axis=1)
    scale = np.max(np.maximum.reduceat(pts, starts) - np.minimum.reduceat(pts, starts), axis=1)
    cross = pts[prev, 0] * pts[:, 1] - pts[prev, 1] * pts[:, 0]
    area = 0.5 * np.add.reduceat(cross, starts)
    repeated = np.minimum.reduceat(step, starts) <= 1e-12 * scale
    return (lengths < 3) | repeated | ~(area > 1e-9 * scale * scale)


def _fit_class(
    outlines: list[np.ndarray], alpha: np.ndarray, harmonics: int, samples: int
) -> list[tuple[FourierContour, float, np.ndarray, Cohesion] | None]:
    """Fourier fit, area, centroid and cohesion of G outlines with one set of options.

    Args:
        outlines: G CCW polygons (m_g, 2), metres, table frame, first point not repeated.
        alpha: (G,) occupied areas, m^2.

    Returns:
        Per outline (FourierContour, area m^2, centroid (2,), Cohesion), or None where
        the curve is degenerate (the caller asks ``scene.make_group``).
    """
    n = harmonics
    count = max(256, 1 << math.ceil(math.log2(8 * n + 1)))
    spectrum = np.fft.fft(_resample(outlines, count), axis=1) / count
    orders = np.arange(-n, n + 1)
    c = spectrum[:, orders % count]
    c1 = c[:, n + 1]
    turn = np.abs(c1) > 1e-12 * np.max(np.abs(c), axis=1)
    c = np.where(turn[:, None], c * np.exp(-1j * orders[None, :] * np.angle(c1)[:, None]), c)
    power = np.abs(c) ** 2
    area = math.pi * np.sum(orders * power, axis=1)
    scale = math.pi * np.sum(np.abs(orders) * power, axis=1)
    # centroid: pi * sum_m m c_m R(-m) / area with R(-m) = sum_q c_{q-m} conj(c_q)
    total = np.zeros(c.shape[0], dtype=complex)
    size = orders.size
    for m in range(-n, n + 1):
        q = np.arange(max(0, m), min(size, size + m))
        lag = np.sum(c[:, q - m] * np.conj(c[:, q]), axis=1)
        total += m * c[:, m + n] * lag
    with np.errstate(divide="ignore", invalid="ignore"):
        centroid = math.pi * total / area
    # cohesion on FourierContour.sample_uniform(samples): dense exact samples, resampled
    dense_n = max(256, 4 * samples, 32 * n)
    dense_spec = np.zeros((c.shape[0], dense_n), dtype=complex)
    dense_spec[:, orders % dense_n] = c
    dense = np.fft.ifft(dense_spec, axis=1) * dense_n
    closed = np.concatenate([dense, dense[:, :1]], axis=1)
    acc = np.zeros(closed.shape)
    np.cumsum(np.abs(np.diff(closed, axis=1)), axis=1, out=acc[:, 1:])
    s = list(acc / acc[:, -1:])
    t = np.broadcast_to(np.arange(samples) / samples, (c.shape[0], samples))
    p = _interp_rows(t, s, list(closed.real)) + 1j * _interp_rows(t, s, list(closed.imag))
    spread = np.mean(np.abs(p - p.mean(axis=1, keepdims=True)), axis=1)
    ok = (area > 1e-12 * scale) & (area > 0) & (spread > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        density = np.clip(alpha / area, 0.0, 1.0)
        regularity = np.clip(np.sqrt(np.maximum(area, 0.0) / math.pi) / spread, 0.0, 1.0)
    out: list[tuple[FourierContour, float, np.ndarray, Cohesion] | None] = []
    for g in range(c.shape[0]):
        if not ok[g]:
            out.append(None)
            continue
        d, r = float(density[g]), float(regularity[g])
        out.append(
            (
                FourierContour(c[g], n),
                float(area[g]),
                np.array([centroid[g].real, centroid[g].imag]),
                Cohesion(d, r, d * r),
            )
        )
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
    batch = _validate(states, radius, harmonics, samples, min_particles, 8.0)
    count = batch.radius.size
    pairs = link_pairs_batch(batch.px, batch.bounds, batch.radius_px)
    pair_scene = batch.scene_of[pairs[:, 0]] if pairs.size else np.zeros(0, dtype=int)
    outlines: dict[int, list[_Outline]] = {}
    for scenes in _canvases(batch):
        keep = np.isin(pair_scene, scenes)
        outlines.update(_outline_canvas(batch, scenes, pairs[keep]))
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
    odd = _needs_cleaning([e[2] for e in entries])
    for e, (k, _, _, _) in enumerate(entries):
        if not odd[e]:
            classes.setdefault((int(batch.harmonics[k]), int(batch.samples[k])), []).append(e)
    for (h, n), members in classes.items():
        alpha = np.array([entries[e][3] for e in members])
        for e, fit in zip(
            members, _fit_class([entries[e][2] for e in members], alpha, h, n), strict=True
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
