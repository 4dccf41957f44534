"""Peaks of a particle mask's distance transform: the particle centres of ``perception``.

Each disc's centre is the point farthest from the background (distance r); two touching
discs are separated by a saddle of depth r. A peak is a pixel that is the maximum of a
square window, plateaus of equal values split by a tiny ramp; only the few pixels that
can be a window maximum (``candidate_maxima``, about two per particle) are examined.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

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
class Maxima:
    """Pixels that may be a window maximum of the DT: row-major (u, v) ints and DT values.

    A superset of every pixel above ``floor`` that is, up to the tie-breaking ramp, not
    below any pixel of its 3x3 neighbourhood; a maximum over any larger window is one of
    them, so each window test only looks at these few pixels (about 2 per particle).
    """

    u: np.ndarray
    v: np.ndarray
    values: np.ndarray


def candidate_maxima(dt: np.ndarray, floor: float) -> Maxima:
    """Candidate peaks of a float32 distance transform above ``floor`` (see ``Maxima``).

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
        return Maxima(empty, empty, np.zeros(0, np.float32))
    uv = found.reshape(-1, 2).astype(int)
    u, v = uv[:, 0], uv[:, 1]
    return Maxima(u, v, dt[v, u])


def _clamp(index: np.ndarray, top: int) -> np.ndarray:
    """``np.clip(index, 0, top)`` for int arrays, without np.clip's per-call overhead."""
    return np.minimum(np.maximum(index, 0), top)


def window_maxima(
    dt: np.ndarray, maxima: Maxima, half: int, floor: float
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


def peaks(dt: np.ndarray, maxima: Maxima, half: int, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance-transform maxima above ``floor``: sub-pixel centres (k, 2) and values (k,).

    A pixel is a peak when it is the maximum of the (2 half + 1)^2 window around it. Each
    centre is refined to the DT-weighted mean of its 3x3 neighbourhood (weights: DT minus
    the peak value plus 1).
    """
    u, v = window_maxima(dt, maxima, half, floor)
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


def drop_junctions(centres: np.ndarray, values: np.ndarray, radius: float) -> np.ndarray:
    """Remove distance-transform peaks that are not particle centres.

    Distinct particles' centres are at least 2 r apart, so two peaks closer than 1.5 r
    cannot both be centres. The common impostor is the junction of three mutually touching
    discs, whose filled interstice makes a DT peak about 1.15 r from each of the three
    centres: peaks with two or more such close neighbours are dropped first, one at a time,
    the most crowded first (then the lower, then the later), each drop lowering its
    neighbours' counts (``_drop_crowded``); of any pair still too close, the lower peak goes.
    One at a time, because a junction's neighbours may be crowded only through it: three
    touching particles whose filled junction pulled their peaks together (dark particles
    in a dim corner) are each close to the junction's peak and to one another, and dropping
    every crowded peak at once dropped all of them.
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
    keep = _drop_crowded(i, j, values, n)
    both = keep[i] & keep[j]
    i, j = i[both], j[both]
    vi, vj = values[i], values[j]
    loses = (vi < vj) | ((vi == vj) & (i < j))  # of a close pair the lower peak goes
    keep[i[loses]] = False
    return centres[keep]


def _drop_crowded(i: np.ndarray, j: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """bool (n,) kept peaks after dropping, one at a time, the peak with the most close
    neighbours while some peak has two or more: the most crowded first, ties to the lower
    peak, then the later index. ``(i, j)``: the close pairs, both ways round."""
    count = np.bincount(i, minlength=n)
    keep = np.ones(n, bool)
    crowded = np.flatnonzero(count >= 2)
    if crowded.size == 0:
        return keep
    if crowded.size == 1:  # one junction: nothing else changes
        keep[crowded] = False
        return keep
    involved = np.isin(i, crowded) | np.isin(j, crowded)
    i, j = i[involved], j[involved]
    neighbours: dict[int, list[int]] = {}
    for a, b in zip(i.tolist(), j.tolist(), strict=True):
        neighbours.setdefault(a, []).append(b)
    counts = {k: int(count[k]) for k in neighbours}
    value = values.tolist()
    # a heap of (-count, value, -index), stale entries skipped: the same order as taking
    # the maximum anew after each drop, in O(k log k) for a long ridge of crowded peaks
    heap = [(-c, value[k], -k) for k, c in counts.items() if c >= 2]
    heapq.heapify(heap)
    while heap:
        c, _, k = heapq.heappop(heap)
        k = -k
        if counts.get(k) != -c:
            continue  # dropped already, or its count fell since
        keep[k] = False
        del counts[k]
        for b in neighbours[k]:
            if b in counts:
                counts[b] -= 1
                if counts[b] >= 2:
                    heapq.heappush(heap, (-counts[b], value[b], -b))
    return keep


def median(values: np.ndarray) -> float:
    """``float(np.median(values))`` of a non-empty float32 array, without its overhead."""
    ordered = np.sort(values)
    k = ordered.size // 2
    if ordered.size % 2:
        return float(ordered[k])
    return float((ordered[k - 1] + ordered[k]) / np.float32(2))
