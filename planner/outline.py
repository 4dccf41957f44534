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
than a loop per group. The component labels are uint16 where they fit, a one-component
raster counts its occupied pixels with one countNonZero, and a one-group raster skips the
per-group sorting and ranking; each shortcut gives the general code's result bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from planner.errors import InvalidInput, NoParticlesFound
from planner.geometry import as_points
from planner.links import link_pairs as link_pairs  # re-exported (was defined here)
from planner.morphology import close_disc as close_disc  # re-exported (was defined here)
from planner.morphology import closing_bits
from planner.morphology import disc_kernel as disc_kernel  # re-exported
from planner.outline_raster import bridge, edges, group_contours, hole_contour, labels_under, rank
from planner.outline_raster import polygons as outline_polygons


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
    # offsets -ceil(r)..ceil(r) hold every pixel centre within r of px (px - base in
    # [0, 1)); one more on either side would lie at least ceil(r) from px: never inside
    reach = int(math.ceil(r_px))
    off = np.arange(-reach, reach + 1)
    base = np.floor(px).astype(np.int64)
    # the squared offsets per axis (n, s), summed on the (n, s, s) window: the same sums as
    # (u - x)^2 + (v - y)^2 pixel by pixel, with one subtraction per row and per column
    dx2 = (base[:, 0, None] + off[None, :] - px[:, 0, None]) ** 2
    dy2 = (base[:, 1, None] + off[None, :] - px[:, 1, None]) ** 2
    inside = dx2[:, None, :] + dy2[:, :, None] <= r_px * r_px  # [particle, v, u]
    width = mask.shape[1]
    window = (off[:, None] * width + off[None, :]).ravel()
    flat = (base[:, 1] * width + base[:, 0])[:, None] + window[None, :]
    mask.reshape(-1)[flat[inside.reshape(len(px), -1)]] = 255
    return mask, origin


def outline_groups(
    mask: np.ndarray,
    centres_px: np.ndarray,
    radius_px: float,
    simplify_px: float = 0.25,
    *,
    occupied: bool = True,
) -> list[Outline]:
    """Split particles into groups and outline each one (largest group first).

    Args:
        mask: uint8 (H, W), non-zero where particles are (the image mask, or rasterised discs).
        centres_px: (n, 2) particle centres in raster coordinates (u, v), n >= 1.
        radius_px: particle radius in raster pixels (>= 1).
        simplify_px: Douglas-Peucker tolerance for the returned polygons (0 keeps all).
        occupied: False: the caller does not read ``occupied_px`` (the sim-state path,
            whose occupied area is its particle count): it is counted only where the ranking
            needs it (groups of equal particle counts) and is NaN otherwise; the groups,
            polygons and order are the same.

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
        return _outline_groups(mask, centres_px, radius_px, simplify_px, (0, 0), occupied)
    crop = mask[y0:y1, x0:x1]
    offset = (x0, y0)
    return _outline_groups(crop, centres_px - [x0, y0], radius_px, simplify_px, offset, occupied)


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
    need_occupied: bool = True,
) -> list[Outline]:
    """``outline_groups`` on a raster that holds everything (trusted inputs); ``offset``
    is the raster's corner in the caller's raster, added to the contours (as integers,
    before any float arithmetic, so the polygons are those of the whole raster);
    ``need_occupied``: ``outline_groups``'s ``occupied``."""
    pairs = link_pairs(centres_px, radius_px)
    closed = closing_bits(mask, radius_px)  # 0/1; bridges are drawn into it
    count, labels = _components(closed)
    lab = labels_under(labels, np.rint(centres_px).astype(int), radius_px)
    root = bridge(closed, lab, pairs, centres_px, radius_px, count)
    group = root[lab]  # each particle's component after bridging
    occupied = _occupied(mask, labels, root, count) if need_occupied else None
    wanted = set(group.tolist()) - {0}
    contours = group_contours(closed, labels, root, wanted)
    for label in wanted - contours.keys():  # a group inside another group's hole
        contours[label] = hole_contour(labels, np.nonzero(root == label)[0])
    order = sorted(wanted)
    if not order:  # no centre lies on the mask
        return []
    shapes = outline_polygons(edges([contours[label] for label in order], offset), simplify_px)
    if len(order) == 1:  # one group: its members are the particles labelled with it
        members = np.flatnonzero(group == order[0])
        area = math.nan if occupied is None else float(occupied[order[0]])
        return [Outline(shapes[0], members, area)]
    # members of each group, ascending (a stable sort keeps the indices in order)
    by_group = np.argsort(group, kind="stable")
    labels_sorted = group[by_group]
    keys = np.array(order)
    lo = np.searchsorted(labels_sorted, keys, side="left").tolist()
    hi = np.searchsorted(labels_sorted, keys, side="right").tolist()
    sizes = np.subtract(hi, lo)
    if occupied is None and np.unique(sizes).size < sizes.size:  # ties: ranked by area
        occupied = _occupied(mask, labels, root, count)
    # without ties the ranking never reads the areas (the sizes order every group)
    occupied_keys = np.full(keys.size, math.nan) if occupied is None else occupied[keys]
    outlines = [
        Outline(contour=polygon, members=by_group[a:b], occupied_px=area)
        for polygon, a, b, area in zip(shapes, lo, hi, occupied_keys.tolist(), strict=True)
    ]
    ranked = rank(sizes, occupied_keys, shapes)
    return [outlines[k] for k in ranked.tolist()]


def _occupied(mask: np.ndarray, labels: np.ndarray, root: np.ndarray, count: int) -> np.ndarray:
    """float (count,) mask pixels per group (indexed by root label) after bridging."""
    if count == 2:  # one component: it holds every mask pixel (a closing holds its mask)
        per_label = np.array([0, cv2.countNonZero(mask)])
    else:
        per_label = np.bincount(labels[mask > 0], minlength=count)
    return np.bincount(root, weights=per_label, minlength=count)


def _components(closed: np.ndarray) -> tuple[int, np.ndarray]:
    """``cv2.connectedComponents(closed, connectivity=8)``: the same algorithm and labels,
    as uint16 when every possible label fits (an 8-connected raster has at most one
    component per 2x2 block), which halves the label raster's memory traffic."""
    h, w = closed.shape
    if -(-h // 2) * -(-w // 2) < 0xFFFF:
        return cv2.connectedComponentsWithAlgorithm(closed, 8, cv2.CV_16U, cv2.CCL_DEFAULT)
    return cv2.connectedComponents(closed, connectivity=8)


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
    outlines = outline_groups(
        mask, (centres - origin) / resolution, radius / resolution, occupied=False
    )
    return [(origin + o.contour * resolution, o.members) for o in outlines]
