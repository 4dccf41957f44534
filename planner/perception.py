"""Particles from a top-down RGB image: colour segmentation, centres, radius, occupied area.

Default (spec): particles are saturated colours of any hue (HSV saturation above about a
third of full scale) on an unsaturated table (grey, white or black). Several hue ranges can
be given at once, as with multi-coloured candies; a pixel is a particle pixel when it falls
in any of them.

Touching particles must not merge: the centres are the peaks of the mask's distance
transform (each disc's centre is the point farthest from the background, at distance r;
two touching discs are separated by a saddle of depth r), found by non-maximum suppression
over a square window of half-width 0.6 r, which spans less than the 2 r between touching
centres (Chebyshev distance >= sqrt(2) r); peaks closer than 1.5 r to two others (the
filled junction of three touching discs) are dropped. The radius, when not configured, is
first guessed as the median distance-transform value at the 3x3 peaks (for the window)
and then set to sqrt(particle pixels / (count * pi)), the disc the particles' area shares.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from planner.errors import InvalidInput, NoParticlesFound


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
        colours: the particle colour classes (any of them counts).
        particle_radius_px: particle radius in pixels; None estimates it from the image.
        min_area_fraction: connected blobs smaller than this fraction of one particle's
            area are dropped from the mask (costs a labelling pass, about 1 ms at 640x480;
            off by default: a speck never becomes a particle anyway, since a centre needs a
            distance-transform peak of at least r / 2, and a group needs a centre).
        min_radius_px: smallest particle radius the detector accepts (pixels).
    """

    colours: tuple[HueRange, ...] = field(default=(HueRange(),))
    particle_radius_px: float | None = None
    min_area_fraction: float = 0.0
    min_radius_px: float = 2.0

    def __post_init__(self) -> None:
        if not self.colours or not all(isinstance(c, HueRange) for c in self.colours):
            raise InvalidInput("colours must be a non-empty tuple of HueRange")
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
    """

    centres_px: np.ndarray
    radius_px: float
    occupied_area_px: float
    mask: np.ndarray
    roi: tuple[int, int, int, int] = (0, 0, 0, 0)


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
    spans = [bounds for colour in settings.colours for bounds in colour.bounds()]
    mask: np.ndarray = cv2.inRange(hsv, *spans[0])
    for lo, hi in spans[1:]:
        cv2.bitwise_or(mask, cv2.inRange(hsv, lo, hi), dst=mask)
    return mask


_RECT3 = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))
_RAMP_STEP = np.float32(1e-5)


@lru_cache(maxsize=16)
def _ramp_block(period: int) -> np.ndarray:
    """float32 (period, period) tie-breaker block: (u mod p + p (v mod p)) * 1e-5.

    Distinct DT values differ by at least ~3e-3 (OpenCV's 5x5 mask weights 1, 1.4, 2.1969),
    and the ramp stays below period^2 * 1e-5, so it only orders equal values. The ramp over
    a raster is this block tiled, so ``block[v % p, u % p]`` is its value at pixel (u, v).
    """
    k = np.arange(period, dtype=np.float32)
    block = (k[None, :] + period * k[:, None]) * _RAMP_STEP
    block.setflags(write=False)
    return block


@lru_cache(maxsize=16)
def _ramp_windows(period: int, half: int) -> np.ndarray:
    """float32 (period^2, (2 half + 1)^2): the ramp over the window around a pixel whose
    (v mod period, u mod period) is (k // period, k % period), for row k."""
    off = np.arange(-half, half + 1)
    pv, pu = np.divmod(np.arange(period * period), period)
    rows = (pv[:, None] + off[None, :]) % period  # (p^2, size)
    cols = (pu[:, None] + off[None, :]) % period
    table = _ramp_block(period)[rows[:, :, None], cols[:, None, :]].reshape(period * period, -1)
    table.setflags(write=False)
    return table


@dataclass(frozen=True, eq=False)
class _Maxima:
    """Pixels that may be a window maximum of the DT: row-major (u, v) ints and DT values.

    A superset of every pixel above ``floor`` that is, up to the tie-breaking ramp, not
    below any pixel of its 3x3 neighbourhood; a maximum over any larger window is one of
    them, so each window test only looks at these few pixels (about 2 per particle).
    """

    u: np.ndarray
    v: np.ndarray
    values: np.ndarray


def _maxima(dt: np.ndarray, floor: float) -> _Maxima:
    """Candidate peaks of a float32 distance transform above ``floor`` (see ``_Maxima``).

    A window maximum p of dt + ramp has dt(p) >= dt(q) - 0.0026 for each 3x3 neighbour q
    (the ramp spans less than 16^2 * 1e-5). On x = scale * dt with scale <= 16 that is
    x_p >= x_q - 0.05, so round(x_p) >= round(x_q) - 1: the test below, on the DT
    quantised to uint8, keeps every candidate (and a few more); likewise dt > floor
    implies round(scale * dt) > floor(scale * floor - 0.5) - 1.
    """
    top = float(cv2.minMaxLoc(dt)[1])
    scale = min(16.0, 250.0 / max(top, 1e-6))  # no saturation below 255
    quantised = cv2.convertScaleAbs(dt, alpha=scale)  # round(scale * dt), saturating
    near_max = cv2.compare(cv2.add(quantised, 1), cv2.dilate(quantised, _RECT3), cv2.CMP_GE)
    _, above = cv2.threshold(quantised, math.floor(scale * floor - 0.5) - 1, 255, cv2.THRESH_BINARY)
    found = cv2.findNonZero(cv2.bitwise_and(near_max, above))
    if found is None:
        empty = np.zeros(0, int)
        return _Maxima(empty, empty, np.zeros(0, np.float32))
    uv = found.reshape(-1, 2).astype(int)
    u, v = uv[:, 0], uv[:, 1]
    return _Maxima(u, v, dt[v, u])


def _clamp(index: np.ndarray, top: int) -> np.ndarray:
    """``np.clip(index, 0, top)`` for int arrays, without np.clip's per-call overhead."""
    return np.minimum(np.maximum(index, 0), top)


def _peak_candidates(
    dt: np.ndarray, maxima: _Maxima, half: int, floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) int arrays of the pixels above ``floor`` that are the maximum of their window.

    The window is (2 half + 1)^2 (clipped at the raster's edge); plateaus of equal DT
    values are split by a tiny ramp (``_ramp_block``), so each peak is one pixel. This is
    exactly ``dt + ramp >= dilate(dt + ramp)`` and ``dt > floor`` (as float32, like
    cv2.threshold), evaluated only at the candidate pixels.
    """
    above = maxima.values > np.float32(floor)
    u, v = maxima.u[above], maxima.v[above]
    if u.size == 0:
        return u, v
    h, w = dt.shape
    size = 2 * half + 1
    off = np.arange(-half, half + 1)
    inside = u.min() >= half and v.min() >= half and u.max() < w - half and v.max() < h - half
    if inside:
        flat = (v * w + u)[:, None] + (off[:, None] * w + off[None, :]).ravel()[None, :]
        uu = vv = None
    else:  # windows clipped at the raster's edge
        uu = _clamp(u[:, None] + off[None, :], w - 1)  # (k, size)
        vv = _clamp(v[:, None] + off[None, :], h - 1)
        flat = ((vv * w)[:, :, None] + uu[:, None, :]).reshape(u.size, -1)
    window = np.take(dt, flat)  # (k, size^2)
    centre = maxima.values[above]
    if size < 16:
        period = min(size + 1, 16)
        phase = (v % period) * period + u % period
        if uu is None or vv is None:
            window += _ramp_windows(period, half)[phase]
        else:
            ramp = (vv % period * period)[:, :, None] + (uu % period)[:, None, :]
            window += np.take(_ramp_block(period), ramp.reshape(u.size, -1))
        centre = centre + np.take(_ramp_block(period), phase)
    keep = centre >= window.max(axis=1)
    return u[keep], v[keep]


def _peaks(
    dt: np.ndarray, maxima: _Maxima, half: int, floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distance-transform maxima above ``floor``: sub-pixel centres (k, 2) and values (k,).

    A pixel is a peak when it is the maximum of the (2 half + 1)^2 window around it. Each
    centre is refined to the DT-weighted mean of its 3x3 neighbourhood (weights: DT minus
    the peak value plus 1).
    """
    u, v = _peak_candidates(dt, maxima, half, floor)
    if u.size == 0:
        return np.zeros((0, 2)), np.zeros(0)
    val = dt[v, u]
    h, w = dt.shape
    uu = _clamp(u[:, None] + _DU3[None, :], w - 1)
    vv = _clamp(v[:, None] + _DV3[None, :], h - 1)
    weight = np.maximum(dt[vv, uu] - (val[:, None] - 1.0), 0.0)
    total = weight.sum(axis=1)
    centres = np.column_stack([(weight * uu).sum(axis=1), (weight * vv).sum(axis=1)])
    return centres / total[:, None], val


_DU3, _DV3 = (a.ravel() for a in np.meshgrid(np.arange(-1, 2), np.arange(-1, 2)))


def detect_particles(
    image_rgb: np.ndarray, settings: SegmentationSettings | None = None
) -> Detection:
    """Find the particles in a top-down RGB image.

    Args:
        image_rgb: uint8 (H, W, 3), RGB channel order.
        settings: colour classes and radius (defaults: any saturated hue, radius estimated).

    Returns:
        The Detection, pixel frame.

    Raises:
        InvalidInput: not a uint8 (H, W, 3) array.
        NoParticlesFound: no particle pixels (e.g. an empty table or a black image), or the
            blobs are smaller than ``settings.min_radius_px``.
    """
    settings = SegmentationSettings() if settings is None else settings
    if not isinstance(settings, SegmentationSettings):
        raise InvalidInput(f"settings must be SegmentationSettings, got {type(settings).__name__}")
    image = check_image(image_rgb)
    mask = colour_mask(image, settings)
    if cv2.countNonZero(mask) == 0:
        raise NoParticlesFound(
            "no particle-coloured pixels in the image (empty table, black or unsaturated image?)"
        )
    H, W = mask.shape
    x, y, w, h = cv2.boundingRect(mask)
    x0, y0 = max(0, x - 1), max(0, y - 1)
    x1, y1 = min(W, x + w + 1), min(H, y + h + 1)
    roi = bounded = mask[y0:y1, x0:x1]
    dt = cv2.distanceTransform(roi, cv2.DIST_L2, cv2.DIST_MASK_5)
    maxima = _maxima(dt, 0.5 * settings.min_radius_px)  # both peak searches' floors are above
    radius = settings.particle_radius_px
    if radius is None:
        cu, cv = _peak_candidates(dt, maxima, 1, settings.min_radius_px)
        values = dt[cv, cu]
        if values.size == 0:
            raise NoParticlesFound(
                f"no blob is thicker than min_radius_px={settings.min_radius_px} pixels"
            )
        radius = _median(values)
    radius = max(radius, settings.min_radius_px)
    if settings.min_area_fraction > 0:
        roi = _drop_small_blobs(roi, settings.min_area_fraction * math.pi * radius * radius)
    centres, values = _peaks(dt, maxima, max(1, int(0.6 * radius)), 0.5 * radius)
    centres = _drop_junctions(centres, values, radius)
    if centres.shape[0]:  # peaks of dropped noise blobs go too
        cu = _clamp(np.rint(centres[:, 0]).astype(int), roi.shape[1] - 1)
        cv = _clamp(np.rint(centres[:, 1]).astype(int), roi.shape[0] - 1)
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
    )


def _drop_junctions(centres: np.ndarray, values: np.ndarray, radius: float) -> np.ndarray:
    """Remove distance-transform peaks that are not particle centres.

    Distinct particles' centres are at least 2 r apart, so two peaks closer than 1.5 r
    cannot both be centres. The common impostor is the junction of three mutually touching
    discs, whose filled interstice makes a DT peak about 1.15 r from each of the three
    centres: a peak with two or more such close neighbours is dropped first; of any pair
    still too close, the lower peak goes.
    """
    if centres.shape[0] < 2:
        return centres
    n = centres.shape[0]
    centred = centres - centres.mean(axis=0)
    sq = np.einsum("ij,ij->i", centred, centred)
    dot = centred @ centred.T
    limit2 = (1.5 * radius) ** 2
    # candidates by a sweep along x (far wider than rounding), then the dense formula's
    # value sq_i + sq_j - 2 dot_ij for each ordered pair, as before
    x = centred[:, 0].copy()
    order = np.argsort(x, kind="stable")
    xs = np.take(x, order)
    reach = 1.5 * radius * (1.0 + 1e-9) + 1e-9 * (math.sqrt(float(sq.max())) + 1.0)
    count = np.searchsorted(xs, xs + reach, side="right") - np.arange(1, n + 1)
    first = np.repeat(np.arange(n), count)
    offset = np.arange(first.size) - np.repeat(np.cumsum(count) - count, count)
    a, b = order[first], order[first + 1 + offset]
    i, j = np.concatenate([a, b]), np.concatenate([b, a])
    d2 = sq[i] + sq[j]
    d2 -= 2.0 * np.take(dot, i * n + j)
    near = d2 < limit2
    i, j = i[near], j[near]  # close pairs, both ways round
    if i.size == 0:
        return centres
    keep = np.bincount(i, minlength=n) < 2
    both = keep[i] & keep[j]
    i, j = i[both], j[both]
    vi, vj = values[i], values[j]
    loses = (vi < vj) | ((vi == vj) & (i < j))  # of a close pair the lower peak goes
    keep[i[loses]] = False
    return centres[keep]


def _median(values: np.ndarray) -> float:
    """``float(np.median(values))`` of a non-empty float32 array, without its overhead."""
    ordered = np.sort(values)
    k = ordered.size // 2
    if ordered.size % 2:
        return float(ordered[k])
    return float((ordered[k - 1] + ordered[k]) / np.float32(2))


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
