"""Seeded initial particle layouts on the table, outside the gate (table frame, metres).

Every layout picks ``n`` sites of a randomly rotated and shifted hexagonal lattice whose
spacing leaves a gap between neighbouring particles (1.15 diameters; 1.04 for piles larger
than half its sites, up to 1000 candies on the default table), then jitters each site by
less than half that gap, so particles never overlap (at rest they touch at most). Which
sites are taken decides the layout:

- ``"blob"``: the sites nearest a random centre under a random elliptic metric, with noise,
  so the boundary is irregular;
- ``"string"``: the sites nearest a random curved band (a quadratic Bezier curve);
- ``"subgroups"``: 2-4 separate blobs;
- ``"near_wall"``: a blob pressed against a table edge or a gate wall;
- ``"random"``: a uniformly random subset of the whole region (dispersed).
"""

from __future__ import annotations

import numpy as np

from planner.workspace import Workspace
from twin.errors import InvalidOption

LAYOUTS: tuple[str, ...] = ("blob", "string", "subgroups", "near_wall", "random")
"""Valid layout names."""

FREE_EDGE_MARGIN_M = 0.045
"""Gap between the outermost particles' centres (less a radius) and a free table edge."""

SPACING_FACTOR = 1.15
"""Lattice spacing as a multiple of the particle diameter."""

DENSE_SPACING_FACTOR = 1.04
"""Lattice spacing of piles too large for ``SPACING_FACTOR`` (up to 1000 candies: about
1400 sites on the default table, a 0.5 mm gap between neighbours)."""

DENSE_FILL = 0.75
"""At most this fraction of the dense lattice's sites is taken (the sparse lattice: half)."""


def layout_region(workspace: Workspace) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) where particle centres may start: the table top minus a
    margin at the free edges and a wider one before the gate wall, metres.

    The free-edge margin (``FREE_EDGE_MARGIN_M``) leaves room to lower the T-tool between a
    pile and the table edge: with less, every approach from behind lands the crossbar on the
    pile and squeezes particles off the unwalled edge."""
    r = workspace.particle_radius_m
    edge = r + FREE_EDGE_MARGIN_M
    gate = r + workspace.wall_thickness_m / 2 + 0.012
    return (
        workspace.table_x[0] + edge,
        workspace.gate_x - gate,
        workspace.table_y[0] + edge,
        workspace.table_y[1] - edge,
    )


def _lattice(
    rng: np.random.Generator, workspace: Workspace, factor: float = SPACING_FACTOR
) -> tuple[np.ndarray, float]:
    """Jittered hexagonal lattice sites (m, 2) covering the layout region, and the spacing
    (``factor`` particle diameters)."""
    r = workspace.particle_radius_m
    s = 2 * r * factor
    x0, x1, y0, y1 = layout_region(workspace)
    c = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    half = 0.5 * np.hypot(x1 - x0, y1 - y0) + s
    k = int(np.ceil(half / s)) + 2
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    pts = np.stack([(i + 0.5 * j) * s, j * s * np.sqrt(3) / 2], axis=-1).reshape(-1, 2)
    a = rng.uniform(0, np.pi / 3)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    pts = pts @ rot.T + c + rng.uniform(-s / 2, s / 2, size=2)
    jit_r = 0.49 * (s - 2 * r) * np.sqrt(rng.uniform(size=len(pts)))
    jit_a = rng.uniform(0, 2 * np.pi, size=len(pts))
    pts = pts + np.stack([jit_r * np.cos(jit_a), jit_r * np.sin(jit_a)], axis=-1)
    inside = (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)
    return pts[inside], s


def _blob_score(rng: np.random.Generator, sites: np.ndarray, centre: np.ndarray, s: float):
    a = rng.uniform(0, np.pi)
    aspect = rng.uniform(1.0, 1.6)
    d = sites - centre
    u = d[:, 0] * np.cos(a) + d[:, 1] * np.sin(a)
    v = -d[:, 0] * np.sin(a) + d[:, 1] * np.cos(a)
    return np.hypot(u, v * aspect) + rng.uniform(0, 1.5 * s, size=len(sites))


def _random_centre(rng: np.random.Generator, region, inset: float) -> np.ndarray:
    x0, x1, y0, y1 = region
    ix = min(inset, (x1 - x0) / 2)
    iy = min(inset, (y1 - y0) / 2)
    return np.array([rng.uniform(x0 + ix, x1 - ix), rng.uniform(y0 + iy, y1 - iy)])


def _string_score(rng: np.random.Generator, sites: np.ndarray, region, s: float):
    x0, x1, y0, y1 = region
    p0 = _random_centre(rng, region, 0.03)
    for _ in range(20):
        p2 = _random_centre(rng, region, 0.03)
        if np.linalg.norm(p2 - p0) > 0.6 * min(x1 - x0, y1 - y0):
            break
    mid = (p0 + p2) / 2
    normal = np.array([-(p2 - p0)[1], (p2 - p0)[0]])
    p1 = mid + normal * rng.uniform(-0.4, 0.4)
    t = np.linspace(0, 1, 200)[:, None]
    curve = (1 - t) ** 2 * p0 + 2 * (1 - t) * t * p1 + t**2 * p2
    d = np.min(np.linalg.norm(sites[:, None, :] - curve[None, :, :], axis=-1), axis=1)
    return d + rng.uniform(0, 0.5 * s, size=len(sites))


def make_layout(rng: np.random.Generator, n: int, layout: str, workspace: Workspace) -> np.ndarray:
    """Initial particle centres for one episode.

    Args:
        rng: the cell's random generator (consumed deterministically).
        n: number of particles, >= 1 and at most the region's lattice capacity.
        layout: one of ``LAYOUTS``.
        workspace: the cell geometry (table, gate, particle radius).

    Returns:
        (n, 2) particle centres, metres, table frame, all in ``layout_region(workspace)``,
        pairwise at least one diameter apart.

    Raises:
        InvalidOption: unknown layout, or ``n`` not a positive int that fits.
    """
    if layout not in LAYOUTS:
        raise InvalidOption(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise InvalidOption(f"particle count must be a positive int, got {n!r}")
    sites, s = _lattice(rng, workspace)
    if n > len(sites) // 2:  # a large pile: a denser lattice (smaller piles are unchanged)
        sites, s = _lattice(rng, workspace, DENSE_SPACING_FACTOR)
        if n > int(DENSE_FILL * len(sites)):
            raise InvalidOption(
                f"particle count must be at most {int(DENSE_FILL * len(sites))}, got {n}"
            )
    region = layout_region(workspace)
    blob_r = s * np.sqrt(n / 3.0)  # rough radius of a hexagonal patch of n sites
    if layout == "random":
        idx = rng.choice(len(sites), size=n, replace=False)
    elif layout == "blob":
        centre = _random_centre(rng, region, blob_r)
        idx = np.argsort(_blob_score(rng, sites, centre, s))[:n]
    elif layout == "near_wall":
        centre = _random_centre(rng, region, blob_r)
        x0, x1, y0, y1 = region
        side = int(rng.integers(4))
        centre = [
            np.array([x0, centre[1]]),
            np.array([x1, centre[1]]),
            np.array([centre[0], y0]),
            np.array([centre[0], y1]),
        ][side]
        if side == 1:  # against a gate wall, not in front of the opening
            half = workspace.gate_opening_m / 2 + blob_r
            sign = 1.0 if rng.uniform() < 0.5 else -1.0
            centre[1] = sign * min(max(half, abs(centre[1])), y1)
        idx = np.argsort(_blob_score(rng, sites, centre, s))[:n]
    elif layout == "string":
        idx = np.argsort(_string_score(rng, sites, region, s))[:n]
    else:  # subgroups
        k = int(rng.integers(2, 5))
        sizes = np.full(k, n // k)
        sizes[: n % k] += 1
        free = np.ones(len(sites), dtype=bool)
        chosen: list[np.ndarray] = []
        centres: list[np.ndarray] = []
        for size in sizes:
            r_g = s * np.sqrt(size / 3.0)
            best = _random_centre(rng, region, r_g)
            for _ in range(30):  # prefer a centre far from the earlier groups
                cand = _random_centre(rng, region, r_g)
                if not centres or min(np.linalg.norm(cand - c) for c in centres) > min(
                    np.linalg.norm(best - c) for c in centres
                ):
                    best = cand
            centres.append(best)
            score = _blob_score(rng, sites, best, s)
            score[~free] = np.inf
            pick = np.argsort(score)[:size]
            free[pick] = False
            chosen.append(pick)
        idx = np.concatenate(chosen)
    return sites[np.sort(idx)].copy()
