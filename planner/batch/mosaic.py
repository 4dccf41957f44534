"""Group outlines of many scenes on one mosaic raster (``planner.batch``, steps 2 and 3).

The discs of all scenes of a canvas are drawn into ONE raster, each scene in its own tile
at an integer pixel offset. Each tile keeps the margin of ``outline.rasterise_discs``
(3 r + 4 px around the discs) and the closing reaches only 2 r from a centre, so tiles can
abut: the closing, connected components and findContours run once for the whole mosaic
and give each tile exactly what its own raster would. The groups are then those of
``outline.outline_groups``, by the same rules (``planner.outline_raster``). Every rounding
step (``floor``/``rint`` of pixel positions, float32 for Douglas-Peucker) is taken in tile
coordinates and only then shifted, as the single-scene path takes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from planner.batch.layout import SceneBatch
from planner.morphology import close_disc
from planner.outline_raster import (
    bridge,
    edges,
    group_contours,
    hole_contour,
    labels_under,
    polygons,
    rank,
)


def pack_tiles(size: np.ndarray, members: np.ndarray) -> tuple[np.ndarray, int, int]:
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


@dataclass(frozen=True, eq=False)
class MosaicOutline:
    """One group's outline: polygon in tile pixels, members (scene-local), occupied pixels."""

    polygon: np.ndarray
    members: np.ndarray
    occupied_px: float


def outline_canvas(
    batch: SceneBatch, scenes: np.ndarray, pairs: np.ndarray
) -> dict[int, list[MosaicOutline]]:
    """``outline.outline_groups`` for the scenes of one canvas, on one mosaic raster."""
    offsets, width, height = pack_tiles(batch.size, scenes)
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
    result: dict[int, list[MosaicOutline]] = {int(k): [] for k in scenes}
    local_index = sel - batch.bounds[scene_of]
    for g in ranked.tolist():
        label = order[g]
        k = int(scenes[label_tile[label]])
        result[k].append(
            MosaicOutline(shapes[g], local_index[group == label], float(occupied[label]))
        )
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
