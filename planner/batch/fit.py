"""Fourier fits and cohesion of many outlines at once (``planner.batch``, steps 4 and 5).

Every outline is resampled by arc length to the same M points (one (G, M) complex array,
one ``np.fft.fft`` call) with ``fourier.fit_fourier``'s normalisation and start-point rule
(c_1 real and positive); cohesion follows ``cohesion.cohesion_from_fourier``'s definition
(the Fourier curve sampled uniformly along its own arc length, one batched inverse FFT).
"""

from __future__ import annotations

import math

import numpy as np

from planner.cohesion import Cohesion
from planner.fourier import FourierContour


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


def needs_cleaning(outlines: list[np.ndarray]) -> np.ndarray:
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


def fit_class(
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
