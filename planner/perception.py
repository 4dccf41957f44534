"""Particles from a top-down RGB image: segmentation, centres, radius, occupied area.

Default (spec, "Default segmentation"): a particle pixel is any pixel whose colour differs
from the table's, the table's colour field estimated from the image itself
(``planner.background``: the mode of the frame's colours, smoothed over vignetting and soft
shadows) or taken from a reference frame of the empty table (``background``). The distance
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
1.5 r to two others (the filled junction of three touching discs) are dropped. The split
needs no crisp edge: with the default rule the distance transform is weighted by the
relative contrast (``gap_contrast``), so where blur has filled the gap between two
particles (paler than their cores) the saddle between their peaks remains. The radius, when not
configured, is first guessed as the median distance-transform value at the 3x3 peaks (for
the window) and then set to sqrt(particle pixels / (count * pi)), the disc the particles'
area shares; ``Detection.radius_source`` says which.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from planner.background import TableModel, cells, difference_mask, estimate_model, reference_model
from planner.calibration import GATE_STRIP
from planner.errors import InvalidInput, NoParticlesFound
from planner.peaks import candidate_maxima, drop_junctions, median, peaks, window_maxima
from planner.table_tracker import TableTracker

TOO_THICK = 1.6
"""Peaks of the distance transform above this many radii are no particle (the densest
pile's highest peak, the filled junction of three touching discs, is about 1.15 r)."""


@dataclass(frozen=True)
class HueRange:
    """One colour class in HSV, with hue in degrees and saturation/value as fractions.

    Attributes:
        hue_min_deg: start of the hue interval, degrees in [0, 360].
        hue_max_deg: end of the interval; when smaller than the start the interval wraps
            through 0 (e.g. 340..20 for red). 0..360 means any hue.
        saturation_min: minimum HSV saturation, 0..1.
        value_min: minimum HSV value (brightness), 0..1; keeps dark noise out.
    """

    hue_min_deg: float = 0.0
    hue_max_deg: float = 360.0
    saturation_min: float = 1.0 / 3.0
    value_min: float = 0.15

    def __post_init__(self) -> None:
        for name in ("hue_min_deg", "hue_max_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 360.0):
                raise InvalidInput(f"{name} must be in 0..360 degrees, got {v}")
        for name in ("saturation_min", "value_min"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise InvalidInput(f"{name} must be a fraction in 0..1, got {v}")

    def bounds(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """cv2.inRange bounds on OpenCV's 8-bit HSV (hue 0..179), one or two intervals."""
        s = int(math.ceil(self.saturation_min * 255))
        v = int(math.ceil(self.value_min * 255))
        h0, h1 = self.hue_min_deg / 2.0, self.hue_max_deg / 2.0
        if h1 - h0 >= 179.5 or (h0 == 0 and h1 >= 179.5):
            spans = [(0, 179)]
        elif h0 <= h1:
            spans = [(int(math.floor(h0)), int(math.ceil(h1)))]
        else:
            spans = [(int(math.floor(h0)), 179), (0, int(math.ceil(h1)))]
        return [
            (np.array([a, s, v], np.uint8), np.array([min(b, 179), 255, 255], np.uint8))
            for a, b in spans
        ]


@dataclass(frozen=True)
class SegmentationSettings:
    """How particles are told from the table.

    Attributes:
        colours: None (default): any colour that differs from the table; or colour classes
            (hue ranges, any of them counts) for the older saturated-colour rule.
        colour_distance: least CIELab Delta E from the table's colour of a particle pixel.
        contrast_fraction: a particle pixel's Delta E is at least this fraction of the
            largest one within 3 pixels (cuts blurred edges near their middle).
        split_fraction: the distance transform (not the mask) leaves out the mask's inner
            pixels (their 3x3 neighbourhood all in the mask) in a valley of Delta E: at most
            this fraction of its closing over 7 x 7 pixels. That is the interstice between
            touching particles that blur filled with their darker rims (dark particles on a
            light table), where no paler gap is left for ``gap_contrast``, so each particle
            keeps its own peak; a step from a pale particle to a vivid neighbour is no
            valley. Chosen on development frames (seeds 0..49, checked on 50..149; realistic
            camera): 0.7 took the dark frames more than 2 % off from 5/50 and 5/100 to 0/50
            and 0/100 (summed count errors 77 -> 4, 131 -> 8), pale from 1/50 to 0, candy
            stayed 0 (14 -> 5); ideal counts unchanged. ``contrast_fraction`` turns it off.
        gap_contrast: the distance transform is weighted by min(1, relative contrast /
            gap_contrast) before its peaks are found (relative contrast: Delta E over the
            largest within 3 pixels): a blurred contact between two touching particles is
            paler than their cores, so the weighting restores the saddle the filled mask
            lost, while the milder shading within one particle (above gap_contrast) does
            not split it.
        table_tolerance: Delta E within which a coarse cell counts as table when the
            table's colour field is estimated (``planner.background``).
        particle_radius_px: particle radius in pixels (e.g. from the calibration); None
            estimates it from the image.
        min_area_fraction: connected blobs smaller than this fraction of one particle's
            area are dropped from the mask (costs a labelling pass, about 1 ms at 640x480;
            off by default: a speck never becomes a particle anyway, since a centre needs a
            distance-transform peak of at least r / 2, and a group needs a centre).
        min_radius_px: smallest particle radius the detector accepts (pixels).
    """

    colours: tuple[HueRange, ...] | None = None
    colour_distance: float = 12.0
    contrast_fraction: float = 0.5
    split_fraction: float = 0.7
    gap_contrast: float = 0.85
    table_tolerance: float = 12.0
    particle_radius_px: float | None = None
    min_area_fraction: float = 0.0
    min_radius_px: float = 2.0

    def __post_init__(self) -> None:
        if self.colours is not None and (
            not self.colours or not all(isinstance(c, HueRange) for c in self.colours)
        ):
            raise InvalidInput("colours must be None or a non-empty tuple of HueRange")
        for name, lo, hi in (
            ("colour_distance", 1.0, 200.0),
            ("contrast_fraction", 0.0, 0.95),
            ("gap_contrast", 0.05, 1.0),
            ("table_tolerance", 1.0, 100.0),
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise InvalidInput(f"{name} must be in {lo}..{hi}, got {v!r}")
        if not (
            isinstance(self.split_fraction, int | float)
            and self.contrast_fraction <= self.split_fraction <= 0.95
        ):
            raise InvalidInput(
                f"split_fraction must be in contrast_fraction..0.95 "
                f"({self.contrast_fraction}..0.95), got {self.split_fraction!r}"
            )
        r = self.particle_radius_px
        if r is not None and not (math.isfinite(r) and r >= self.min_radius_px):
            raise InvalidInput(
                f"particle_radius_px must be None or >= {self.min_radius_px}, got {r}"
            )
        if not 0.0 <= self.min_area_fraction < 1.0:
            raise InvalidInput(f"min_area_fraction must be in [0, 1), got {self.min_area_fraction}")
        if not (math.isfinite(self.min_radius_px) and self.min_radius_px >= 1.0):
            raise InvalidInput(f"min_radius_px must be >= 1, got {self.min_radius_px}")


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


def check_image(image: object) -> np.ndarray:
    """Validate an RGB image: uint8 numpy array (H, W, 3) with H, W >= 8.

    Raises:
        InvalidInput: anything else (with what was received).
    """
    if not isinstance(image, np.ndarray):
        raise InvalidInput(f"image must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InvalidInput(f"image must be uint8 RGB, got dtype {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3:
        raise InvalidInput(f"image must have shape (H, W, 3) RGB, got {image.shape}")
    if image.shape[0] < 8 or image.shape[1] < 8:
        raise InvalidInput(f"image must be at least 8x8 pixels, got {image.shape[:2]}")
    return image


def colour_mask(image_rgb: np.ndarray, settings: SegmentationSettings) -> np.ndarray:
    """uint8 (H, W) mask, 255 where a pixel is in any of the settings' colour classes."""
    hsv = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2HSV)
    spans = [bounds for colour in settings.colours or (HueRange(),) for bounds in colour.bounds()]
    mask: np.ndarray = cv2.inRange(hsv, *spans[0])
    for lo, hi in spans[1:]:
        cv2.bitwise_or(mask, cv2.inRange(hsv, lo, hi), dst=mask)
    return mask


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
    if region is not None and not (
        isinstance(region, np.ndarray)
        and region.dtype == np.uint8
        and region.shape == image_rgb.shape[:2]
    ):
        raise InvalidInput(f"region must be a uint8 mask of shape {image_rgb.shape[:2]}")
    if settings.colours is not None:
        check_exposure(image_rgb[::8, ::8].astype(np.float32))
        mask = colour_mask(image_rgb, settings)
        mask = mask if region is None else attached_strip(cv2.bitwise_and(mask, region), region)
        return mask, None
    model: TableModel
    rgb_cells = cells(image_rgb)
    check_exposure(rgb_cells)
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
    mask, weight = difference_mask(image_rgb, model, settings.colour_distance, fractions)
    if region is None and background is None:
        mask = _drop_border_strips(mask)
    elif region is not None:
        mask = attached_strip(mask, region)
    return mask, weight


def attached_strip(mask: np.ndarray, region: np.ndarray) -> np.ndarray:
    """The mask where the region is ``GATE_STRIP`` (the gate's opening beyond the table's
    edge) kept only next to a blob on the table's part of the region (a straggler balanced
    on the edge: its disc reaches at most a diameter, about 1.5 strip widths, past the
    table's part), and set to 255 there; the box's floor or delivered candies seen along
    the strip are dropped (their ridge would outnumber the particles' peaks and set the
    radius, and the particles on the table would be taken for walls).

    Args:
        mask: uint8 (H, W), non-zero on particle pixels (modified in place and returned).
        region: uint8 (H, W), 255 on the table, ``GATE_STRIP`` on the strip, 0 elsewhere.
    """
    strip = cv2.compare(region, np.full_like(region, GATE_STRIP), cv2.CMP_EQ)
    x, y, w, h = cv2.boundingRect(strip)
    if w == 0:
        return mask
    width = cv2.countNonZero(strip) / max(w, h)  # the strip's width across, pixels
    limit = 1.5 * width
    pad = int(math.ceil(limit)) + 1
    H, W = mask.shape
    x0, y0, x1, y1 = max(0, x - pad), max(0, y - pad), min(W, x + w + pad), min(H, y + h + pad)
    sub = mask[y0:y1, x0:x1]
    table_side = (region[y0:y1, x0:x1] == 255) & (sub > 0)
    in_strip = strip[y0:y1, x0:x1] > 0
    if not table_side.any():
        sub[in_strip] = 0
        return mask
    far = cv2.distanceTransform(np.where(table_side, 0, 255).astype(np.uint8), cv2.DIST_L2, 3)
    count, labels = cv2.connectedComponents(np.where(sub > 0, 255, 0).astype(np.uint8))
    reach = np.zeros(count, bool)
    reach[labels[table_side]] = True
    reach[0] = False
    keep = reach[labels[in_strip]] & (far[in_strip] <= limit)
    sub[in_strip] = np.where(keep, 255, 0).astype(np.uint8)
    return mask


def _drop_border_strips(mask: np.ndarray) -> np.ndarray:
    """The mask without blobs along the frame's border that are no particles: blobs that
    touch the border and span more than a third of the frame's width or height, or cover
    more than 5 % of it (the floor, a wall or the box around a table that does not fill
    the frame; without a known table region nothing else tells them from particles)."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = mask.shape
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    bw, bh = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
    border = (x == 0) | (y == 0) | (x + bw == w) | (y + bh == h)
    big = (bw > w / 3) | (bh > h / 3) | (stats[:, cv2.CC_STAT_AREA] > 0.05 * h * w)
    drop = border & big
    drop[0] = False
    if not np.any(drop):
        return mask
    keep = np.where(drop, 0, 255).astype(np.uint8)
    keep[0] = 0
    return keep[labels]


def check_exposure(small: np.ndarray) -> None:
    """Refuse frames that cannot show particles: black, or saturated (overexposed).

    Args:
        small: float32 (h, w, 3) a reduced copy of the frame (block means or samples).

    Raises:
        NoParticlesFound: the frame is (nearly) black, or most of it is clipped at 255.
    """
    if float(small.max()) <= 8.0:
        raise NoParticlesFound("the image is black (every level <= 8): no particle can be seen")
    # the darkest channel of each cell (element-wise: several times a reduction's speed)
    darkest = np.minimum(np.minimum(small[:, :, 0], small[:, :, 1]), small[:, :, 2])
    clipped = np.count_nonzero(darkest >= 250)
    if clipped > 0.5 * small.shape[0] * small.shape[1]:
        raise NoParticlesFound(
            f"the image is saturated ({100 * clipped / (small.shape[0] * small.shape[1]):.0f} % "
            "of it is clipped white): reduce the exposure"
        )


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
    mask, core = particle_mask(image, settings, region, background, tracker)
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
    if core is None:
        dt = cv2.distanceTransform(roi, cv2.DIST_L2, cv2.DIST_MASK_5)
    else:  # weight 0: the filled interstices (``split_fraction``) are background for it
        weight = core[y0:y1, x0:x1]
        inner = cv2.bitwise_and(roi, cv2.compare(weight, np.zeros_like(weight), cv2.CMP_GT))
        dt = cv2.distanceTransform(inner, cv2.DIST_L2, cv2.DIST_MASK_5)
        dt *= weight
    maxima = candidate_maxima(dt, 0.5 * settings.min_radius_px)  # both searches' floors are above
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
