"""Group outlines: the spec's "expanded outline" of particle groups, computed on a raster.

Spec (fixed): two particles are in one group when the gap between their edges is less than
one particle diameter (centre distance < 4 r); a group's contour is the outer boundary of
the morphological closing of its particles' discs with a disc of radius r.

Both the image path (the segmentation mask) and the sim-state path (discs rasterised at a
fine resolution, ``rasterise_discs``) go through ``outline_groups``, so they give the same
contour up to the raster resolution.

One subtlety, documented here because the two rules of the spec disagree slightly: a
closing with a disc of radius r only bridges two discs of radius r when their gap is below
2 (sqrt(3) - 1) r ~= 1.46 r (a radius-r disc sitting on the gap's mid-line touches both
discs beyond that). For linked pairs with a gap between 1.46 r and 2 r the closing leaves
two pieces; there we join the pieces with a thin bridge (a segment between the two
centres, r / 3 wide; shortest links first, only as many as needed to connect the group),
so each group (by the gap rule) has exactly one outline while adding almost no area: the
outline follows the bridge like the narrow neck the closing itself forms just below
1.46 r. Wherever the closing already joins a group, the outline is the plain closing.

Speed (the perception chain's budget is a few milliseconds): the closing runs on
bit-packed rows (``planner.morphology``), only over the mask's bounding box, and the
per-group bookkeeping (bridges, members, polygons) is done in a few array passes rather
than a loop per group.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from planner.errors import InvalidInput, NoParticlesFound
from planner.geometry import as_points
from planner.morphology import close_disc as close_disc  # re-exported (was defined here)
from planner.morphology import closing_bits
from planner.morphology import disc_kernel as disc_kernel  # re-exported

_CHUNK = 512


@dataclass(frozen=True, eq=False)
class Outline:
    """The outline of one group on a raster.

    Attributes:
        contour: (m, 2) float, raster coordinates (pixel centres at integers), positive
            shoelace area in (u, v), first point not repeated; moved half a pixel outward
            from the boundary pixel centres so it runs along the region's edge.
        members: int (k,) indices of the group's particles in the centres given.
        occupied_px: number of mask pixels in the group's region.
    """

    contour: np.ndarray
    members: np.ndarray
    occupied_px: float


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


def link_pairs(centres: np.ndarray, radius: float) -> np.ndarray:
    """Pairs (k, 2) of indices i < j whose edge gap is below one diameter (distance < 4 r).

    Args:
        centres: (n, 2) finite floats, any units.
        radius: particle radius in the same units.

    Returns:
        int (k, 2), sorted by i then j. Squared distances are expanded as
        |a|^2 + |b|^2 - 2 a.b about the centres' mean.
    """
    n = centres.shape[0]
    limit2 = (4.0 * radius) ** 2
    centred = centres - centres.mean(axis=0)
    sq = np.einsum("ij,ij->i", centred, centred)
    if 1 < n <= _CHUNK:
        return _link_pairs_swept(centred, sq, limit2)
    out = []
    for start in range(0, n, _CHUNK):
        block = centred[start : start + _CHUNK]
        d2 = sq[start : start + _CHUNK, None] + sq[None, :]
        d2 -= 2.0 * (block @ centred.T)
        i, j = np.divmod(np.flatnonzero(d2 < limit2), n)  # row-major, like np.nonzero
        i += start
        keep = i < j
        out.append(np.column_stack([i[keep], j[keep]]))
    if not out:
        return np.zeros((0, 2), dtype=int)
    return np.vstack(out).astype(int)


def _link_pairs_swept(centred: np.ndarray, sq: np.ndarray, limit2: float) -> np.ndarray:
    """``link_pairs`` for one block of centres: the same squared distances, evaluated only
    for the pairs whose x offset could be below the limit (a sweep along sorted x)."""
    n = centred.shape[0]
    dot = centred @ centred.T  # the same product the block formula uses
    x = centred[:, 0].copy()
    order = np.argsort(x, kind="stable")
    xs = np.take(x, order)
    # far wider than the expanded formula's rounding (~1e-16 of |a|^2 + |b|^2)
    reach = math.sqrt(limit2) * (1.0 + 1e-9) + 1e-9 * (math.sqrt(float(sq.max())) + 1.0)
    count = np.searchsorted(xs, xs + reach, side="right") - np.arange(1, n + 1)
    first = np.repeat(np.arange(n), count)
    offset = np.arange(first.size) - np.repeat(np.cumsum(count) - count, count)
    a, b = order[first], order[first + 1 + offset]
    i, j = np.minimum(a, b), np.maximum(a, b)
    d2 = sq[i] + sq[j]
    d2 -= 2.0 * np.take(dot, i * n + j)
    near = d2 < limit2
    codes = np.sort(i[near] * n + j[near])
    return np.column_stack(np.divmod(codes, n))


def rasterise_discs(
    centres: np.ndarray, radius: float, resolution: float
) -> tuple[np.ndarray, np.ndarray]:
    """Draw filled discs on a fresh raster that holds them all with room for the closing.

    A pixel is set when its centre lies within ``radius`` of a disc centre, so a disc covers
    pi r^2 pixels on average (cv2.circle draws about 0.3 px wider).

    Args:
        centres: (n, 2) finite floats (e.g. metres in the table frame).
        radius: disc radius, same units.
        resolution: size of one raster pixel, same units.

    Returns:
        (mask uint8 (H, W), origin (2,)): pixel (u, v) has its centre at
        ``origin + resolution * (u, v)`` (no axis flip).
    """
    margin = 3.0 * radius + 4.0 * resolution
    origin = np.floor((centres.min(axis=0) - margin) / resolution) * resolution  # grid-aligned
    size = np.ceil((centres.max(axis=0) + margin - origin) / resolution).astype(int) + 1
    mask = np.zeros((int(size[1]), int(size[0])), dtype=np.uint8)
    px = (centres - origin) / resolution
    r_px = radius / resolution
    reach = int(math.ceil(r_px)) + 1
    off = np.arange(-reach, reach + 1)
    du, dv = np.meshgrid(off, off)
    base = np.floor(px).astype(np.int64)
    u = base[:, 0, None] + du.ravel()[None, :]
    v = base[:, 1, None] + dv.ravel()[None, :]
    inside = (u - px[:, 0, None]) ** 2 + (v - px[:, 1, None]) ** 2 <= r_px * r_px
    mask[v[inside], u[inside]] = 255
    return mask, origin


def _clamp(index: np.ndarray, top: int) -> np.ndarray:
    """``np.clip(index, 0, top)`` for int arrays, without np.clip's per-call overhead."""
    return np.minimum(np.maximum(index, 0), top)


def _labels_at(labels: np.ndarray, centres: np.ndarray, radius_px: float) -> np.ndarray:
    """Component label under each centre (searching the disc's footprint if the centre is 0)."""
    h, w = labels.shape
    u = _clamp(np.rint(centres[:, 0]).astype(int), w - 1)
    v = _clamp(np.rint(centres[:, 1]).astype(int), h - 1)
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


def _edges(raws: list[np.ndarray], offset: tuple[int, int]) -> list[tuple[np.ndarray, np.ndarray]]:
    """findContours outputs -> (m, 2) float edges (and float32 copies): shifted by the
    integer ``offset``, positive area, moved half a pixel out onto the region's edge (all
    contours in one vectorised pass)."""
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


def _find(parent: list[int], k: int) -> int:
    """Union-find root of k (with path halving)."""
    while parent[k] != k:
        parent[k] = parent[parent[k]]
        k = parent[k]
    return k


def _bridge(
    closed: np.ndarray,
    labels: np.ndarray,
    lab: np.ndarray,
    pairs: np.ndarray,
    centres_px: np.ndarray,
    radius_px: float,
    count: int,
) -> np.ndarray:
    """Join linked pairs the closing left apart with thin bridges drawn into ``closed``.

    Kruskal order (shortest links first), only as many as needed to connect each group.

    Returns:
        int (count,): the component each closing component belongs to after bridging (the
        smallest label of its bridged set).
    """
    root = list(range(count))
    split = pairs[lab[pairs[:, 0]] != lab[pairs[:, 1]]] if pairs.size else pairs
    if split.shape[0] == 0:
        return np.arange(count)
    step = centres_px[split[:, 0]] - centres_px[split[:, 1]]
    gaps = np.sqrt(step[:, 0] * step[:, 0] + step[:, 1] * step[:, 1])  # = norm(axis=1)
    ordered = split[np.argsort(gaps)]
    lab_list = lab.tolist()
    chosen = []
    for i, j in ordered.tolist():
        ra, rb = _find(root, lab_list[i]), _find(root, lab_list[j])
        if ra == rb or lab_list[i] == 0 or lab_list[j] == 0:
            continue
        root[max(ra, rb)] = min(ra, rb)
        chosen.append((i, j))
    if chosen:
        ends = np.rint(centres_px[np.array(chosen).ravel()]).astype(np.int32).reshape(-1, 2, 2)
        thickness = max(1, int(round(radius_px / 3.0)))
        cv2.polylines(closed, list(ends), False, 255, thickness, cv2.LINE_8)
    return np.array([_find(root, k) for k in range(count)])


def outline_groups(
    mask: np.ndarray, centres_px: np.ndarray, radius_px: float, simplify_px: float = 0.25
) -> list[Outline]:
    """Split particles into groups and outline each one (largest group first).

    Args:
        mask: uint8 (H, W), non-zero where particles are (the image mask, or rasterised discs).
        centres_px: (n, 2) particle centres in raster coordinates (u, v), n >= 1.
        radius_px: particle radius in raster pixels (>= 1).
        simplify_px: Douglas-Peucker tolerance for the returned polygons (0 keeps all).

    Returns:
        One Outline per group, sorted by particle count then occupied pixels, descending.

    Raises:
        InvalidInput: radius below one pixel or mask/centres of the wrong shape.
    """
    if mask.ndim != 2 or mask.dtype != np.uint8:
        raise InvalidInput(f"mask must be a 2-D uint8 array, got {mask.dtype} {mask.shape}")
    if not (math.isfinite(radius_px) and radius_px >= 1.0):
        raise InvalidInput(f"radius_px must be at least 1 pixel, got {radius_px}")
    x0, y0, x1, y1 = _crop(mask, centres_px, radius_px)
    if (x0, y0, x1, y1) == (0, 0, mask.shape[1], mask.shape[0]):
        return _outline_groups(mask, centres_px, radius_px, simplify_px, (0, 0))
    crop = mask[y0:y1, x0:x1]
    return _outline_groups(crop, centres_px - [x0, y0], radius_px, simplify_px, (x0, y0))


def _crop(mask: np.ndarray, centres_px: np.ndarray, radius_px: float) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1): the part of the raster the outlines depend on.

    The closing never leaves the mask's bounding box (a pixel beyond it has background
    within r on that side), ``close_disc`` and findContours pad on their own, and the
    centres' label search windows and bridges (r / 3 wide) fit in the margin kept around
    them. The corner is kept at even coordinates, so OpenCV's labelling (which scans
    2x2 blocks) numbers the components as on the whole raster.
    """
    h, w = mask.shape
    x, y, bw, bh = cv2.boundingRect(mask)
    if bw == 0 or centres_px.shape[0] == 0:
        return 0, 0, w, h
    reach = int(math.ceil(radius_px)) + max(1, int(round(radius_px / 3.0))) + 2
    lo = np.floor(centres_px.min(axis=0)) - reach
    hi = np.ceil(centres_px.max(axis=0)) + reach + 1
    x0 = max(0, min(x - 1, int(lo[0])))
    y0 = max(0, min(y - 1, int(lo[1])))
    x1 = min(w, max(x + bw + 1, int(hi[0])))
    y1 = min(h, max(y + bh + 1, int(hi[1])))
    return x0 - x0 % 2, y0 - y0 % 2, x1, y1


def _outline_groups(
    mask: np.ndarray,
    centres_px: np.ndarray,
    radius_px: float,
    simplify_px: float,
    offset: tuple[int, int],
) -> list[Outline]:
    """``outline_groups`` on a raster that holds everything (trusted inputs); ``offset``
    is the raster's corner in the caller's raster, added to the contours (as integers,
    before any float arithmetic, so the polygons are those of the whole raster)."""
    pairs = link_pairs(centres_px, radius_px)
    closed = closing_bits(mask, radius_px)  # 0/1; bridges are drawn into it
    count, labels = cv2.connectedComponents(closed, connectivity=8)
    lab = _labels_at(labels, centres_px, radius_px)
    root = _bridge(closed, labels, lab, pairs, centres_px, radius_px, count)
    group = root[lab]  # each particle's component after bridging
    per_label = np.bincount(labels[mask > 0], minlength=count)
    occupied = np.bincount(root, weights=per_label, minlength=count)
    wanted = set(group.tolist()) - {0}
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
    for label in wanted - contours.keys():  # a group inside another group's hole
        sub_all = np.isin(labels, np.nonzero(root == label)[0]).astype(np.uint8)
        x, y, w, h = cv2.boundingRect(sub_all)
        inner, _ = cv2.findContours(
            np.ascontiguousarray(sub_all[y : y + h, x : x + w]),
            cv2.RETR_EXTERNAL,
            cv2.CHAIN_APPROX_NONE,
        )
        contours[label] = max(inner, key=len) + np.array([x, y])
    order = sorted(wanted)
    if not order:  # no centre lies on the mask
        return []
    edges = _edges([contours[label] for label in order], offset)
    # members of each group, ascending (a stable sort keeps the indices in order)
    by_group = np.argsort(group, kind="stable")
    labels_sorted = group[by_group]
    keys = np.array(order)
    lo = np.searchsorted(labels_sorted, keys, side="left").tolist()
    hi = np.searchsorted(labels_sorted, keys, side="right").tolist()
    polygons = _polygons(edges, simplify_px)
    occupied_keys = occupied[keys]
    outlines = [
        Outline(contour=polygon, members=by_group[a:b], occupied_px=area)
        for polygon, a, b, area in zip(polygons, lo, hi, occupied_keys.tolist(), strict=True)
    ]
    # most particles first, then most occupied pixels, then leftmost (stable, like sorted())
    size = np.subtract(hi, lo)
    rank = np.lexsort((-occupied_keys, -size))
    ranked_size, ranked_occupied = size[rank], occupied_keys[rank]
    same = (ranked_size[1:] == ranked_size[:-1]) & (ranked_occupied[1:] == ranked_occupied[:-1])
    if np.any(same):  # ties: the leftmost outline first
        lengths = [p.shape[0] for p in polygons]
        starts = np.cumsum(lengths) - lengths
        left = np.minimum.reduceat(np.concatenate(polygons)[:, 0], starts)
        rank = np.lexsort((left, -occupied_keys, -size))
    return [outlines[k] for k in rank.tolist()]


def _polygons(edges: list[tuple[np.ndarray, np.ndarray]], simplify_px: float) -> list[np.ndarray]:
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


def check_radius(radius: object, name: str = "radius") -> float:
    """Validate a positive, finite particle radius and return it as ``float``.

    Raises:
        InvalidInput: not a positive finite number.
    """
    if isinstance(radius, bool):
        raise InvalidInput(f"{name} must be a positive number, got {radius!r}")
    try:
        r = float(radius)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidInput(f"{name} must be a positive number, got {radius!r}") from None
    if not (math.isfinite(r) and r > 0):
        raise InvalidInput(f"{name} must be finite and > 0, got {r}")
    return r


def check_centres(centres: object, min_particles: int = 3) -> np.ndarray:
    """Validate particle centres (n, 2) and require at least ``min_particles`` of them.

    Raises:
        InvalidInput: wrong shape, non-numeric, NaN/inf.
        NoParticlesFound: fewer than ``min_particles`` centres (an empty list included).
    """
    empty = (isinstance(centres, list | tuple) and len(centres) == 0) or (
        isinstance(centres, np.ndarray) and centres.size == 0
    )
    pts = np.zeros((0, 2)) if empty else as_points(centres, "centres")
    if pts.shape[0] < min_particles:
        raise NoParticlesFound(
            f"need at least {min_particles} particles to form a group, got {pts.shape[0]}"
        )
    return pts


def outlines_from_particles(
    centres: np.ndarray, radius: float, pixels_per_radius: float = 8.0
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Group outlines from particle centres without an image (the sim-state path).

    The discs are rasterised with ``pixels_per_radius`` pixels per radius (coarser if the
    particles spread over more than 4096 pixels) and outlined exactly like an image mask.

    Args:
        centres: (n >= 1, 2) finite centres (e.g. metres, table frame), trusted.
        radius: particle radius, same units, > 0.

    Returns:
        [(contour (m, 2) in the centres' units and frame, positive area; members (k,)), ...],
        largest group first.
    """
    extent = float(np.max(np.ptp(centres, axis=0))) + 8.0 * radius
    resolution = max(radius / pixels_per_radius, extent / 4096.0)
    mask, origin = rasterise_discs(centres, radius, resolution)
    outlines = outline_groups(mask, (centres - origin) / resolution, radius / resolution)
    return [(origin + o.contour * resolution, o.members) for o in outlines]
