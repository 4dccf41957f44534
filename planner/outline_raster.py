"""Group bookkeeping on a closed raster: the rules ``outline_groups`` and the batch share.

Given the closing of the particles' discs (``planner.morphology``) and its connected
components, these functions find each particle's component, bridge linked pairs the
closing left apart, pick each group's outer contour and turn the contours into the
returned polygons, then rank the groups. ``planner.outline.outline_groups`` applies them to
one raster, ``planner.batch`` to a mosaic of many scenes' tiles, so both give the same
groups, polygons and order.

Coordinates are raster pixels (u, v) with pixel centres at integers (u right, v down).
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def _clamp(index: np.ndarray, top: int) -> np.ndarray:
    """``np.clip(index, 0, top)`` for int arrays, without np.clip's per-call overhead."""
    return np.minimum(np.maximum(index, 0), top)


def labels_under(labels: np.ndarray, pixels: np.ndarray, radius_px: float) -> np.ndarray:
    """Component label under each centre (searching the disc's footprint if the centre is 0).

    Args:
        labels: int (H, W) component labels (0: background).
        pixels: int (n, 2) rounded centres (u, v), clamped to the raster here.
        radius_px: particle radius, pixels.

    Returns:
        int (n,): the label under each centre, else the most frequent label within the
        disc's reach, else 0.
    """
    h, w = labels.shape
    u = _clamp(pixels[:, 0], w - 1)
    v = _clamp(pixels[:, 1], h - 1)
    lab = labels[v, u].copy()
    reach = max(1, int(math.ceil(radius_px)))
    for k in np.nonzero(lab == 0)[0]:
        win = labels[
            max(0, v[k] - reach) : v[k] + reach + 1, max(0, u[k] - reach) : u[k] + reach + 1
        ]
        hits = win[win > 0]
        if hits.size:
            lab[k] = int(np.bincount(hits).argmax())
    return lab


def _find(parent: list[int], k: int) -> int:
    """Union-find root of k (with path halving)."""
    while parent[k] != k:
        parent[k] = parent[parent[k]]
        k = parent[k]
    return k


def _shortest_first(
    split: np.ndarray, centres_px: np.ndarray, scene: np.ndarray | None
) -> np.ndarray:
    """The pairs ``split`` (k, 2) by centre distance (Kruskal order), each scene's pairs
    sorted among themselves when ``scene`` (int per particle) is given."""
    step = centres_px[split[:, 0]] - centres_px[split[:, 1]]
    gaps = np.sqrt(step[:, 0] * step[:, 0] + step[:, 1] * step[:, 1])  # = norm(axis=1)
    if scene is None:
        return split[np.argsort(gaps)]
    split_scene = scene[split[:, 0]]
    parts = []
    for k in np.unique(split_scene):
        mine = split_scene == k
        parts.append(split[mine][np.argsort(gaps[mine])])
    return np.concatenate(parts)


def bridge(
    closed: np.ndarray,
    lab: np.ndarray,
    pairs: np.ndarray,
    centres_px: np.ndarray,
    radius_px: float,
    count: int,
    scene: np.ndarray | None = None,
    shift: np.ndarray | None = None,
) -> np.ndarray:
    """Join linked pairs the closing left apart with thin bridges drawn into ``closed``.

    A bridge is the segment between the two rounded centres, ``round(r / 3)`` pixels wide
    (at least 1). Kruskal order (shortest links first), only as many as needed to connect
    each group.

    Args:
        closed: uint8 (H, W) closed raster, modified in place (bridges drawn as 255).
        lab: int (n,) component label of each particle (0: none).
        pairs: int (k, 2) linked pairs (``planner.links``), indices into ``lab``.
        centres_px: (n, 2) centres, pixels (of each particle's own tile, see ``shift``).
        radius_px: particle radius, pixels.
        count: number of component labels (0 included).
        scene: int (n,) scene of each particle on a mosaic (pairs are ordered per scene),
            or None for one scene.
        shift: int (n, 2) offset from each particle's tile to ``closed``, or None.

    Returns:
        int (count,): the component each closing component belongs to after bridging (the
        smallest label of its bridged set).
    """
    split = pairs[lab[pairs[:, 0]] != lab[pairs[:, 1]]] if pairs.size else pairs
    if split.shape[0] == 0:
        return np.arange(count)
    root = list(range(count))
    lab_list = lab.tolist()
    chosen = []
    for i, j in _shortest_first(split, centres_px, scene).tolist():
        ra, rb = _find(root, lab_list[i]), _find(root, lab_list[j])
        if ra == rb or lab_list[i] == 0 or lab_list[j] == 0:
            continue
        root[max(ra, rb)] = min(ra, rb)
        chosen.append((i, j))
    if chosen:
        ends = np.array(chosen).ravel()
        points = np.rint(centres_px[ends]).astype(np.int32)
        if shift is not None:
            points += shift[ends].astype(np.int32)
        thickness = max(1, int(round(radius_px / 3.0)))
        cv2.polylines(closed, list(points.reshape(-1, 2, 2)), False, 255, thickness, cv2.LINE_8)
    return np.array([_find(root, k) for k in range(count)])


def group_contours(
    closed: np.ndarray, labels: np.ndarray, root: np.ndarray, wanted: set[int]
) -> dict[int, np.ndarray]:
    """The outer contour (findContours output) of each wanted group that has one.

    Args:
        closed: uint8 (H, W) closed raster with its bridges.
        labels: int (H, W) components of the closing (before bridging).
        root: int (count,) group of each component (``bridge``).
        wanted: groups to outline (root labels, 0 excluded).

    Returns:
        {group: int32 (m, 1, 2) contour in raster pixels}; a group inside another group's
        hole has no external contour and is missing (see ``hole_contour``).
    """
    contours: dict[int, np.ndarray] = {}
    found, _ = cv2.findContours(closed, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    root_list = root.tolist()
    for raw in found:
        first = int(labels[raw[0, 0, 1], raw[0, 0, 0]])
        if first == 0:  # the contour starts on a bridge: look along it
            on = labels[raw[:, 0, 1], raw[:, 0, 0]]
            first = int(on[on > 0][0]) if np.any(on > 0) else 0
        label = root_list[first]
        if label in wanted and label not in contours:
            contours[label] = raw
    return contours


def hole_contour(labels: np.ndarray, components: np.ndarray) -> np.ndarray:
    """Outer contour of a group inside another group's hole, in ``labels``' pixels.

    Args:
        labels: int (H, W) components (a view of the part of the raster holding the group).
        components: int labels of the group's components.
    """
    sub_all = np.isin(labels, components).astype(np.uint8)
    x, y, w, h = cv2.boundingRect(sub_all)
    inner, _ = cv2.findContours(
        np.ascontiguousarray(sub_all[y : y + h, x : x + w]),
        cv2.RETR_EXTERNAL,
        cv2.CHAIN_APPROX_NONE,
    )
    return max(inner, key=len) + np.array([x, y])


def edges(raws: list[np.ndarray], offset: tuple[int, int]) -> list[tuple[np.ndarray, np.ndarray]]:
    """findContours outputs -> (m, 2) float edges (and float32 copies): shifted by the
    integer ``offset``, positive area, moved half a pixel out onto the region's edge (all
    contours in one vectorised pass)."""
    if len(raws) == 1 and len(raws[0]) >= 5:
        return [_edge(raws[0], offset)]
    lengths = np.array([len(raw) for raw in raws])
    ends = np.cumsum(lengths)
    first = ends - lengths
    raw_pts = np.concatenate(raws).reshape(-1, 2) + np.array(offset)
    count = raw_pts.shape[0]
    index = np.arange(count)
    # cyclic neighbours along each contour of >= 3 points (smaller ones are not moved and
    # have no area; their neighbours only need to be valid indices: themselves)
    big = lengths >= 3
    fb, eb = first[big], ends[big]
    small = np.repeat(~big, lengths)
    nxt = index + 1
    nxt[eb - 1] = fb
    ahead = index + 2
    ahead[eb - 2], ahead[eb - 1] = fb, fb + 1
    behind = index - 2
    behind[fb], behind[fb + 1] = eb - 2, eb - 1
    if small.any():
        nxt[small] = ahead[small] = behind[small] = index[small]
    # 1-D gathers (np.take) are much faster than fancy indexing of (n, 2) arrays
    x, y = raw_pts[:, 0].astype(np.int64), raw_pts[:, 1].astype(np.int64)
    # orientation (exact integer shoelace, as cv2.contourArea): reverse the negative ones
    twice_area = np.add.reduceat(x * np.take(y, nxt) - y * np.take(x, nxt), first)
    if np.any(twice_area < 0):
        flip = np.repeat(twice_area < 0, lengths)
        order = np.where(flip, np.repeat(first + ends - 1, lengths) - index, index)
        x, y = np.take(x, order), np.take(y, order)
    tx = (np.take(x, ahead) - np.take(x, behind)).astype(float)
    ty = (np.take(y, ahead) - np.take(y, behind)).astype(float)
    norm = np.sqrt(tx * tx + ty * ty)  # = hypot: small integers, exact squares
    movable = (norm > 0) & np.repeat(lengths >= 5, lengths)
    scale = np.where(movable, 0.5 / np.maximum(norm, 1e-12), 0.0)
    moved = np.column_stack([x + ty * scale, y - tx * scale])
    moved32 = moved.astype(np.float32)
    return [(moved[a:b], moved32[a:b]) for a, b in zip(first.tolist(), ends.tolist(), strict=True)]


def _edge(raw: np.ndarray, offset: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``edges`` of one contour of >= 5 points: the same integer and float operations,
    with shifted copies in place of the index gathers."""
    pts = raw.reshape(-1, 2) + np.array(offset)
    x, y = pts[:, 0].astype(np.int64), pts[:, 1].astype(np.int64)
    twice_area = int(np.sum(x[:-1] * y[1:] - y[:-1] * x[1:])) + int(x[-1] * y[0] - y[-1] * x[0])
    if twice_area < 0:
        x, y = x[::-1], y[::-1]
    tx = (np.concatenate([x[2:], x[:2]]) - np.concatenate([x[-2:], x[:-2]])).astype(float)
    ty = (np.concatenate([y[2:], y[:2]]) - np.concatenate([y[-2:], y[:-2]])).astype(float)
    norm = np.sqrt(tx * tx + ty * ty)
    scale = np.where(norm > 0, 0.5 / np.maximum(norm, 1e-12), 0.0)
    moved = np.column_stack([x + ty * scale, y - tx * scale])
    return moved, moved.astype(np.float32)


def _simplified(edge: np.ndarray, edge32: np.ndarray, simplify_px: float) -> np.ndarray:
    """An edge (m, 2) (and its float32 copy) as the returned polygon: Douglas-Peucker with
    ``simplify_px`` (0 keeps every point); fewer than 3 boundary pixels give the pixel box."""
    if edge.shape[0] < 3:
        lo, hi = edge.min(axis=0) - 0.5, edge.max(axis=0) + 0.5
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    if simplify_px > 0:
        approx = cv2.approxPolyDP(edge32.reshape(-1, 1, 2), simplify_px, True)
        if approx.shape[0] >= 3:
            return approx.reshape(-1, 2).astype(float)
    return edge


def polygons(edges: list[tuple[np.ndarray, np.ndarray]], simplify_px: float) -> list[np.ndarray]:
    """``_simplified`` of each edge (and float32 copy), converting the Douglas-Peucker
    outputs to float in one pass."""
    if simplify_px <= 0:
        return [_simplified(edge, edge32, simplify_px) for edge, edge32 in edges]
    approx = [
        cv2.approxPolyDP(edge32, simplify_px, True) if edge.shape[0] >= 3 else None
        for edge, edge32 in edges
    ]
    kept = [a for a in approx if a is not None and a.shape[0] >= 3]
    if not kept:
        return [_simplified(edge, edge32, simplify_px) for edge, edge32 in edges]
    lengths = [a.shape[0] for a in kept]
    ends = np.cumsum(lengths).tolist()
    joined = np.concatenate(kept).reshape(-1, 2).astype(float)
    out = []
    k = 0
    for (edge, edge32), a in zip(edges, approx, strict=True):
        if a is not None and a.shape[0] >= 3:
            out.append(joined[ends[k] - lengths[k] : ends[k]])
            k += 1
        else:
            out.append(_simplified(edge, edge32, 0.0))
    return out


def rank(
    size: np.ndarray,
    occupied: np.ndarray,
    polygons: list[np.ndarray],
    tile: np.ndarray | None = None,
) -> np.ndarray:
    """Order of the groups: most particles first, then most occupied pixels, then the
    leftmost polygon (stable, like ``sorted``).

    Args:
        size: int (g,) particles per group.
        occupied: (g,) occupied pixels per group (only compared where sizes tie).
        polygons: the g polygons (m, 2), pixels.
        tile: int (g,) scene of each group on a mosaic (ranked scene by scene, scenes in
            ascending order), or None for one scene.

    Returns:
        int (g,) indices, first group first.
    """
    keys = (-occupied, -size) if tile is None else (-occupied, -size, tile)
    order = np.lexsort(keys)
    ranked_size, ranked_occupied = size[order], occupied[order]
    same = (ranked_size[1:] == ranked_size[:-1]) & (ranked_occupied[1:] == ranked_occupied[:-1])
    if tile is not None:
        ranked_tile = tile[order]
        same &= ranked_tile[1:] == ranked_tile[:-1]
    if np.any(same):  # ties: the leftmost outline first
        lengths = [p.shape[0] for p in polygons]
        starts = np.cumsum(lengths) - lengths
        left = np.minimum.reduceat(np.concatenate(polygons)[:, 0], starts)
        order = np.lexsort((left, *keys))
    return order
