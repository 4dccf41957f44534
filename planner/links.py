"""Linked pairs: the spec's grouping rule, two particles are linked when the gap between
their edges is below one particle diameter (centre distance < 4 r).

``link_pairs`` serves one scene (``planner.outline``), ``link_pairs_batch`` many scenes at
once (``planner.batch``); the batch hands a scene to ``link_pairs`` wherever the two
formulas could round differently, so both link exactly the same pairs.
"""

from __future__ import annotations

import math

import numpy as np

_CHUNK = 512
"""Centres per block of the expanded distance formula in ``link_pairs``."""

_LINK_BUDGET = 1 << 21
"""Pair distances evaluated per vectorised block in ``link_pairs_batch``."""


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


def link_pairs_batch(px: np.ndarray, bounds: np.ndarray, radius_px: np.ndarray) -> np.ndarray:
    """Linked pairs (centre distance < 4 r) of every scene, as global indices.

    Args:
        px: (P, 2) centres of all scenes, concatenated (scene k at ``bounds[k]:bounds[k+1]``).
        bounds: int (S + 1,) scene offsets into ``px``.
        radius_px: (S,) particle radius per scene, same units as ``px``.

    Returns:
        int (L, 2) pairs (i, j), i < j in the same scene, sorted by scene, then i, then j
        (the order ``link_pairs`` gives within one scene).

    The distances here are plain differences; ``link_pairs`` expands
    |a - b|^2 = |a|^2 + |b|^2 - 2 a.b, which rounds differently. A scene with a pair whose
    squared distance is within rounding of the threshold (particles on a lattice exactly
    4 r apart) is therefore handed to ``link_pairs`` itself, so the batch links
    exactly the pairs a single scene links.
    """
    sizes = np.diff(bounds)
    near_scenes: set[int] = set()
    order = np.argsort(sizes, kind="stable")
    out = []
    start = 0
    while start < order.size:  # scenes of similar size share one padded block
        nmax = int(sizes[order[start]])
        stop = start + 1
        while stop < order.size and (stop - start + 1) * int(sizes[order[stop]]) ** 2 <= max(
            _LINK_BUDGET, int(sizes[order[stop]]) ** 2
        ):
            stop += 1
        block = order[start:stop]
        nmax = int(sizes[block].max())
        pad = np.full((block.size, nmax, 2), np.nan)
        local = np.arange(nmax)
        valid = local[None, :] < sizes[block, None]
        pad[valid] = px[(bounds[block, None] + local[None, :])[valid]]
        limit2 = (4.0 * radius_px[block]) ** 2
        spread2 = np.nanmax(np.sum((pad - np.nanmean(pad, axis=1, keepdims=True)) ** 2, -1), 1)
        tol = 1e-10 * (limit2 + 4.0 * spread2)  # far above either formula's rounding
        rows = max(1, _LINK_BUDGET // max(1, block.size * nmax))
        x, y = pad[:, :, 0], pad[:, :, 1]
        for r0 in range(0, nmax, rows):
            dx = x[:, r0 : r0 + rows, None] - x[:, None, :]
            dy = y[:, r0 : r0 + rows, None] - y[:, None, :]
            d2 = dx * dx + dy * dy
            near = np.abs(d2 - limit2[:, None, None]) <= tol[:, None, None]
            if near.any():
                near_scenes.update(int(x) for x in block[np.nonzero(near.any(axis=(1, 2)))[0]])
            s, i, j = np.nonzero(d2 < limit2[:, None, None])
            i = i + r0
            keep = i < j
            base = bounds[block[s[keep]]]
            out.append(np.column_stack([block[s[keep]], base + i[keep], base + j[keep]]))
        start = stop
    allp = np.vstack(out) if out else np.zeros((0, 3), dtype=int)
    if near_scenes:
        allp = allp[~np.isin(allp[:, 0], list(near_scenes))]
        exact = [
            np.column_stack([np.full(len(lp), k), lp + bounds[k]])
            for k in sorted(near_scenes)
            for lp in [link_pairs(px[bounds[k] : bounds[k + 1]], float(radius_px[k]))]
        ]
        allp = np.vstack([allp, *exact])
    # blocks mix scenes, but each scene's pairs stay in (i, j) order
    return allp[np.argsort(allp[:, 0], kind="stable"), 1:].astype(int)
