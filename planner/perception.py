"""Particles from a top-down RGB image: segmentation, centres, radius, occupied area.

Default (spec, "Default segmentation"): a particle pixel is any pixel whose colour differs
from the table's, the table's colour field estimated from the image itself
(``planner.background``: the mode of the frame's colours, smoothed over vignetting and soft
shadows; kept between an episode's frames by ``planner.table_tracker``) or taken from a
reference frame of the empty table (``planner.reference_model``). The difference
(``planner.table_difference``) is examined only in boxes around the cells that differ from
the table, and with a table region only over its cells (``planner.region_info``). The distance
is CIELab's Delta E linearised at the table's colour; a pixel counts when it is above
``colour_distance`` (raised to 0.3 of the particles' typical contrast) and above
``contrast_fraction`` of the largest Delta E within 3 pixels, i.e. each particle's edge is
cut near the middle of its own blurred edge, whatever its colour (pale grains on a dark
table, dark beans on a light one, saturated candies on grey). Giving ``colours`` (hue
ranges) instead selects the older rule: saturated colours of those hues.

Touching particles must not merge: the centres are the peaks (``planner.peaks``) of the
mask's distance transform (each disc's centre is the point farthest from the background,
at distance r; two touching discs are separated by a saddle of depth r), found by
non-maximum suppression over a square window of half-width 0.6 r, which spans less than
the 2 r between touching centres (Chebyshev distance >= sqrt(2) r); peaks closer than
1.5 r to two others (the filled junction of three touching discs) are dropped one at a
time, the most crowded first (``planner.peaks.drop_junctions``), and of a close pair the
lower goes; before that, a peak too thick for one particle (touching particles that blur
merged into one blob) is split where its ridges run (``planner.thick_peaks``). When the
subgroups of a pile lie apart, the distance transform and its candidate peaks are computed
over each one's box only (``planner.box_dt``). The split
needs no crisp edge: with the default rule the distance transform is weighted by the
relative contrast (``gap_contrast``), so where blur has filled the gap between two
particles (paler than their cores) the saddle between their peaks remains, and it leaves out
the filled interstices, valleys of Delta E inside the mask (``split_fraction``), where the
particles' darker rims left no paler gap (dark beans on a light table). The radius, when not
configured, is first guessed as the median distance-transform value at the 3x3 peaks (for
the window) and then set to sqrt(particle pixels / (count * pi)), the disc the particles'
area shares; ``Detection.radius_source`` says which.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from planner.background import TableModel, cells, estimate_model
from planner.box_dt import apart, candidate_maxima_in, mask_rects, weight_over, weighted_dt
from planner.calibration import GATE_STRIP
from planner.errors import InvalidInput, NoParticlesFound
from planner.hue import HueRange, colour_mask
from planner.image_checks import check_exposure, check_image
from planner.mask_filters import attached_strip, drop_border_strips
from planner.peaks import candidate_maxima, drop_junctions, median, peaks, window_maxima
from planner.reference_model import reference_model
from planner.region_info import region_cells, region_info
from planner.segmentation_settings import SegmentationSettings
from planner.table_difference import difference_boxed, full_frame
from planner.table_tracker import TableTracker
from planner.thick_peaks import split_thick

TOO_THICK = 1.6
"""Peaks of the distance transform above this many radii are no particle (the densest
pile's highest peak, the filled junction of three touching discs, is about 1.15 r)."""


@dataclass(frozen=True, eq=False)
class Detection:
    """Particles found in one image (pixel frame: u right, v down).

    Attributes:
        centres_px: (n, 2) float particle centres (u, v), pixels.
        radius_px: particle radius, pixels (configured or estimated).
        occupied_area_px: particle pixels in the mask (after noise removal), pixels^2.
        mask: uint8 (H, W), 255 on particle pixels.
        roi: (x, y, w, h) of the image region holding the mask plus a 2 r margin, where the
            group closing has room; pixels outside it are background.
        radius_source: "configured" (from the settings, e.g. the calibration) or
            "estimated" (from the image).
    """

    centres_px: np.ndarray
    radius_px: float
    occupied_area_px: float
    mask: np.ndarray
    roi: tuple[int, int, int, int] = (0, 0, 0, 0)
    radius_source: str = "estimated"


def particle_mask(
    image_rgb: np.ndarray,
    settings: SegmentationSettings,
    region: np.ndarray | None = None,
    background: np.ndarray | None = None,
    tracker: TableTracker | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """``(mask, weight)``: uint8 (H, W), 255 on particle pixels, and float32 (H, W) weights
    of the distance transform (relative contrast, ``core_fraction``), None for hue ranges.

    Args:
        image_rgb: uint8 (H, W, 3) RGB (checked).
        settings: the segmentation settings.
        region: optional uint8 (H, W), non-zero where the table is (the rest is ignored).
        background: optional uint8 (H, W, 3) RGB frame of the empty table.
        tracker: optional ``TableTracker`` of this camera: the table's colour field is kept
            from earlier frames while the table still matches it (without ``background``).

    Raises:
        InvalidInput: a region or background of the wrong shape or type.
    """
    mask, weight, origin, _ = _mask_and_weight(image_rgb, settings, region, background, tracker)
    return mask, None if weight is None else full_frame(weight, origin, mask.shape)


def _mask_and_weight(
    image_rgb: np.ndarray,
    settings: SegmentationSettings,
    region: np.ndarray | None,
    background: np.ndarray | None,
    tracker: TableTracker | None,
) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int], list[tuple[int, int, int, int]]]:
    """``particle_mask`` with the weight over a box only (``difference_boxed``): ``(mask,
    weight, (x, y), boxes)``, the weight's top-left pixel at (x, y), 0 outside it, and the
    frame boxes (x0, y0, x1, y1) that hold every mask pixel (empty: unknown)."""
    if region is not None and not (
        isinstance(region, np.ndarray)
        and region.dtype == np.uint8
        and region.shape == image_rgb.shape[:2]
    ):
        raise InvalidInput(f"region must be a uint8 mask of shape {image_rgb.shape[:2]}")
    if settings.colours is not None:
        check_exposure(image_rgb[::8, ::8].astype(np.float32))
        mask = colour_mask(image_rgb, settings.colours)
        mask = mask if region is None else attached_strip(cv2.bitwise_and(mask, region), region)
        return mask, None, (0, 0), []
    model: TableModel
    if region is not None and background is None:  # only the cells meeting the region
        rgb_cells, inner = region_cells(image_rgb, region_info(region).bbox)
    else:
        rgb_cells = inner = cells(image_rgb)
    check_exposure(inner)
    if background is not None:
        model = reference_model(background, image_rgb, rgb_cells)
        if region is not None:
            model = replace(
                model, pixel_region=region, candidates=cv2.bitwise_and(model.candidates, region)
            )
    elif tracker is not None:
        model = tracker.model(image_rgb, region, settings.table_tolerance, rgb_cells)
    else:
        model = estimate_model(image_rgb, region, settings.table_tolerance, rgb_cells)
    fractions = (settings.contrast_fraction, settings.gap_contrast, settings.split_fraction)
    mask, weight, origin, boxes = difference_boxed(
        image_rgb, model, settings.colour_distance, fractions
    )
    if region is None and background is None:
        mask = drop_border_strips(mask)
    elif region is not None:
        mask = attached_strip(mask, region)
    return mask, weight, origin, boxes


def detect_particles(
    image_rgb: np.ndarray,
    settings: SegmentationSettings | None = None,
    region: np.ndarray | None = None,
    background: np.ndarray | None = None,
    tracker: TableTracker | None = None,
) -> Detection:
    """Find the particles in a top-down RGB image.

    Args:
        image_rgb: uint8 (H, W, 3), RGB channel order.
        settings: segmentation and radius (defaults: any colour unlike the table's, radius
            estimated).
        region: optional uint8 (H, W) mask of the table (particles only where non-zero).
        background: optional uint8 (H, W, 3) RGB frame of the empty table.
        tracker: optional ``planner.table_tracker.TableTracker`` of this camera (keeps the
            table's colour field between the frames of an episode).

    Returns:
        The Detection, pixel frame.

    Raises:
        InvalidInput: not a uint8 (H, W, 3) array; a region or background of another size.
        NoParticlesFound: no particle pixels (e.g. an empty table), a black or saturated
            frame, or blobs smaller than ``settings.min_radius_px``.
    """
    settings = SegmentationSettings() if settings is None else settings
    if not isinstance(settings, SegmentationSettings):
        raise InvalidInput(f"settings must be SegmentationSettings, got {type(settings).__name__}")
    image = check_image(image_rgb)
    mask, core, (ox, oy), boxes = _mask_and_weight(image, settings, region, background, tracker)
    x, y, w, h = cv2.boundingRect(mask)
    if w == 0:  # no particle pixel at all
        raise NoParticlesFound(
            "no particle found: no pixel differs from the table's colour (an empty table?)"
            if settings.colours is None
            else "no particle-coloured pixels in the image (empty table or unsaturated image?)"
        )
    H, W = mask.shape
    x0, y0 = max(0, x - 1), max(0, y - 1)
    x1, y1 = min(W, x + w + 1), min(H, y + h + 1)
    roi = bounded = mask[y0:y1, x0:x1]
    rects: list[tuple[int, int, int, int]] = []
    if core is None:
        dt = cv2.distanceTransform(roi, cv2.DIST_L2, cv2.DIST_MASK_5)
    else:  # weight 0: the filled interstices (``split_fraction``) are background for it
        weight = weight_over(core, (ox, oy), (x0, y0, x1, y1))
        rects = mask_rects(roi, boxes, (x0, y0)) if len(boxes) > 1 else []
        if len(rects) > 1 and apart(rects):  # a pile's subgroups: only their own boxes
            dt = weighted_dt(roi, weight, rects)
        else:
            rects = []
            inner = cv2.bitwise_and(roi, roi, mask=np.greater(weight, 0).view(np.uint8))
            dt = cv2.distanceTransform(inner, cv2.DIST_L2, cv2.DIST_MASK_5)
            dt *= weight
    floor = 0.5 * settings.min_radius_px  # both searches' floors are above
    maxima = candidate_maxima_in(dt, floor, rects) if rects else candidate_maxima(dt, floor)
    cu, cv = window_maxima(dt, maxima, 1, settings.min_radius_px)
    values = dt[cv, cu]
    if values.size == 0:
        raise NoParticlesFound(
            f"no blob is thicker than min_radius_px={settings.min_radius_px} pixels"
        )
    if region is not None and values.size:
        # the typical peak of a whole disc: delivered candies show on the gate's strip only
        # as slivers cut by the table's edge, so peaks there count only when none lies on
        # the table proper, and then the largest (a straggler overhanging the edge is whole)
        on_strip = region[y0:y1, x0:x1][cv, cu] == GATE_STRIP
        values = values[~on_strip] if not on_strip.all() else values.max(keepdims=True)
    core_radius = max(_typical(values), settings.min_radius_px)  # the cores' DT peak
    radius = settings.particle_radius_px or core_radius
    if settings.min_area_fraction > 0:
        roi = _drop_small_blobs(roi, settings.min_area_fraction * math.pi * radius * radius)
    centres, values = peaks(dt, maxima, max(1, int(0.6 * core_radius)), 0.5 * core_radius)
    thick = values > TOO_THICK * core_radius  # no particle: a wall, the floor, a tool
    if np.any(thick):
        centres, values = centres[~thick], values[~thick]
    centres, values = split_thick(centres, values, dt, core_radius)  # blur-merged particles
    centres = drop_junctions(centres, values, core_radius)
    # peaks of dropped noise blobs go too; without dropped blobs every centre is on the
    # mask when the peak floor exceeds 1.4 (a background pixel next to a peak would cap its
    # DT at the diagonal step 1.4, and the centre rounds to a pixel of the peak's 3x3)
    if centres.shape[0] and (roi is not bounded or 0.5 * radius < 1.5):
        cu = np.minimum(np.maximum(np.rint(centres[:, 0]).astype(int), 0), roi.shape[1] - 1)
        cv = np.minimum(np.maximum(np.rint(centres[:, 1]).astype(int), 0), roi.shape[0] - 1)
        centres = centres[roi[cv, cu] > 0]
    if centres.shape[0] == 0:
        raise NoParticlesFound(f"no particle of radius about {radius:.1f} px found")
    area_px = float(cv2.countNonZero(roi))
    if settings.particle_radius_px is None:  # refine: the disc whose area the blobs share
        radius = max(math.sqrt(area_px / (centres.shape[0] * math.pi)), settings.min_radius_px)
    if roi is not bounded:  # specks were dropped: a new mask around the new ROI
        mask = np.zeros_like(mask)
        mask[y0:y1, x0:x1] = roi
    margin = int(math.ceil(2 * radius)) + 3
    rx0, ry0 = max(0, x - margin), max(0, y - margin)
    rx1, ry1 = min(W, x + w + margin), min(H, y + h + margin)
    return Detection(
        centres_px=centres + np.array([x0, y0], dtype=float),
        radius_px=float(radius),
        occupied_area_px=area_px,
        mask=mask,
        roi=(rx0, ry0, rx1 - rx0, ry1 - ry0),
        radius_source="estimated" if settings.particle_radius_px is None else "configured",
    )


def _typical(values: np.ndarray) -> float:
    """The particles' DT peak value: the most common of the 3x3 peaks' values (bins of a
    quarter pixel, then the median of the values within 15 % of that bin), so the ridges
    of a few large non-particle blobs (a wall, the floor) do not move it."""
    if values.size < 8:
        return median(values)
    bins = np.floor(values * 4.0).astype(int)
    best = (np.bincount(bins).argmax() + 0.5) / 4.0
    near = values[np.abs(values - best) <= 0.15 * best]
    return median(near) if near.size else median(values)


def _drop_small_blobs(mask: np.ndarray, min_area_px: float) -> np.ndarray:
    """The mask without connected blobs of fewer than ``min_area_px`` pixels."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    small = stats[:, cv2.CC_STAT_AREA] < min_area_px
    small[0] = False
    if not np.any(small):
        return mask
    keep = np.where(small, 0, 255).astype(np.uint8)
    keep[0] = 0
    return keep[labels]


__all__ = [
    "TOO_THICK",
    "Detection",
    "HueRange",
    "SegmentationSettings",
    "attached_strip",
    "check_exposure",
    "check_image",
    "colour_mask",
    "detect_particles",
    "particle_mask",
]
