"""Deterministic synthetic top-down images: coloured discs on a grey table, centres known.

Used by the perception tests, the service's tests and the early demo; ``hex_pile`` gives
the centres of a compact pile for tests and benchmarks of the sim-state path. Same arguments, same
image: every random choice comes from ``numpy.random.default_rng(seed)``.

The discs are drawn anti-aliased at sub-pixel centres (each pixel blends the disc colour by
its covered fraction, clip(r + 1/2 - d, 0, 1), so a disc covers pi r^2 pixels on average)
in saturated colours (HSV saturation
0.75..1, as with mixed candies) on a mid-grey table with a little sensor noise, so they
pass the default segmentation. Layouts: ``"pile"`` (one loose heap, a share of the discs
placed touching a neighbour), ``"scatter"`` (uniform over the image), ``"clusters"``
(three heaps).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInput

PALETTE_HSV = (
    (0.0, 0.85, 0.9),  # red
    (30.0, 0.9, 0.95),  # orange
    (55.0, 0.9, 0.9),  # yellow
    (120.0, 0.8, 0.75),  # green
    (210.0, 0.85, 0.85),  # blue
    (280.0, 0.75, 0.8),  # purple
    (330.0, 0.8, 0.9),  # pink
)
"""Candy colours as (hue degrees, saturation, value)."""

LAYOUTS = ("pile", "scatter", "clusters")


@dataclass(frozen=True, eq=False)
class SyntheticImage:
    """A generated image with its ground truth.

    Attributes:
        image: uint8 (H, W, 3) RGB.
        centres_px: (n, 2) true disc centres (u, v), pixels.
        radius_px: true disc radius, pixels.
    """

    image: np.ndarray
    centres_px: np.ndarray
    radius_px: float


def hex_pile(n: int, radius: float) -> np.ndarray:
    """The ``n`` points of a hexagonal grid of touching discs nearest the origin: a compact
    pile, (n, 2), in the units of ``radius`` (centre spacing 2 * radius; ties kept in grid
    order, so the same arguments give the same points)."""
    d = 2 * radius
    k = int(np.ceil(np.sqrt(n))) + 2
    grid = np.array(
        [
            [d * (i + 0.5 * (j % 2)), d * j * math.sqrt(3) / 2]
            for i in range(-k, k + 1)
            for j in range(-k, k + 1)
        ]
    )
    return grid[np.argsort(np.linalg.norm(grid, axis=1), kind="stable")[:n]]


def _hsv_to_rgb(h_deg: float, s: float, v: float) -> tuple[int, int, int]:
    c = v * s
    hp = (h_deg % 360.0) / 60.0
    x = c * (1 - abs(hp % 2 - 1))
    r, g, b = [(c, x, 0), (x, c, 0), (0, c, x), (0, x, c), (x, 0, c), (c, 0, x)][int(hp) % 6]
    m = v - c
    return int(round(255 * (r + m))), int(round(255 * (g + m))), int(round(255 * (b + m)))


def _check_size(size: tuple[int, int]) -> tuple[int, int]:
    if len(size) != 2 or min(size) < 16 or max(size) > 8192:
        raise InvalidInput(f"size must be (height, width), each 16..8192, got {size}")
    return int(size[0]), int(size[1])


def place_discs(
    rng: np.random.Generator,
    n: int,
    radius_px: float,
    size: tuple[int, int] = (480, 640),
    layout: str = "pile",
    touching_fraction: float = 0.3,
) -> np.ndarray:
    """Non-overlapping disc centres (n, 2) in pixels, a share of them touching a neighbour.

    Raises:
        InvalidInput: unknown layout, bad counts, or the discs do not fit the image.
    """
    if layout not in LAYOUTS:
        raise InvalidInput(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if not (isinstance(n, int) and n >= 1):
        raise InvalidInput(f"n must be a positive integer, got {n!r}")
    if not 0.0 <= touching_fraction <= 1.0:
        raise InvalidInput(f"touching_fraction must be in [0, 1], got {touching_fraction}")
    H, W = _check_size(size)
    r = float(radius_px)
    lo = np.array([r + 2.0, r + 2.0])
    hi = np.array([W - r - 3.0, H - r - 3.0])
    if n * math.pi * r * r > 0.45 * (hi - lo).prod():
        raise InvalidInput(f"{n} discs of radius {r} px do not fit a {W}x{H} image")
    spread = math.sqrt(n * math.pi * r * r / 0.35) / 2.5
    heaps = {"pile": 1, "scatter": 0, "clusters": 3}[layout]
    hub = [rng.uniform(lo + 0.3 * (hi - lo), hi - 0.3 * (hi - lo)) for _ in range(heaps)]
    out = np.zeros((n, 2))
    k = 0
    for _ in range(400 * n):
        if k == n:
            break
        if k and rng.random() < touching_fraction:
            angle = rng.uniform(0, 2 * math.pi)
            p = out[rng.integers(k)] + (2 * r + rng.uniform(0.0, 0.3)) * np.array(
                [math.cos(angle), math.sin(angle)]
            )
        elif heaps:
            p = hub[rng.integers(heaps)] + rng.normal(0.0, spread / math.sqrt(heaps), 2)
        else:
            p = rng.uniform(lo, hi)
        if np.any(p < lo) or np.any(p > hi):
            continue
        if k and np.min(np.sum((out[:k] - p) ** 2, axis=1)) < (2 * r) ** 2:
            continue
        out[k] = p
        k += 1
    if k < n:
        raise InvalidInput(f"could place only {k} of {n} discs; use a larger image")
    return out


def render_discs(
    centres_px: np.ndarray,
    radius_px: float,
    size: tuple[int, int] = (480, 640),
    seed: int = 0,
    table_grey: int = 140,
    noise: float = 2.0,
    colours_hsv: Sequence[tuple[float, float, float]] | None = None,
) -> SyntheticImage:
    """Draw discs at the given centres (pixels) on a grey table.

    Colours come from ``colours_hsv`` (one (hue degrees, saturation, value) per disc) or,
    when None, at random from ``PALETTE_HSV``.

    Raises:
        InvalidInput: bad size or centres.
    """
    H, W = _check_size(size)
    centres = np.array(centres_px, dtype=float)
    if centres.ndim != 2 or centres.shape[1] != 2 or not np.all(np.isfinite(centres)):
        raise InvalidInput(f"centres_px must be finite (n, 2), got shape {centres.shape}")
    rng = np.random.default_rng(seed)
    canvas = np.full((H, W, 3), float(table_grey))
    reach = int(math.ceil(radius_px)) + 2
    off = np.arange(-reach, reach + 1)
    if colours_hsv is not None and len(colours_hsv) != len(centres):
        raise InvalidInput(f"colours_hsv needs {len(centres)} entries, got {len(colours_hsv)}")
    for k, (u, v) in enumerate(centres):
        if colours_hsv is None:
            h, s, val = PALETTE_HSV[int(rng.integers(len(PALETTE_HSV)))]
            h, val = h + rng.uniform(-5, 5), val * rng.uniform(0.9, 1.0)
        else:
            h, s, val = colours_hsv[k]
        colour = np.array(_hsv_to_rgb(h, s, val))
        us = np.clip(int(round(u)) + off, 0, W - 1)
        vs = np.clip(int(round(v)) + off, 0, H - 1)
        dist = np.hypot(us[None, :] - u, vs[:, None] - v)
        cover = np.clip(radius_px + 0.5 - dist, 0.0, 1.0)[..., None]  # pixel-area coverage
        patch = canvas[vs[:, None], us[None, :]]
        canvas[vs[:, None], us[None, :]] = patch * (1.0 - cover) + colour * cover
    image = canvas
    if noise > 0:
        jitter = rng.normal(0.0, noise, image.shape)
        image = image + jitter
    image = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    return SyntheticImage(image=image, centres_px=centres, radius_px=float(radius_px))


def make_scene_image(
    n: int,
    seed: int = 0,
    radius_px: float = 6.0,
    size: tuple[int, int] = (480, 640),
    layout: str = "pile",
    touching_fraction: float = 0.3,
) -> SyntheticImage:
    """A reproducible image of ``n`` discs in the given layout (see ``place_discs``)."""
    rng = np.random.default_rng(seed)
    centres = place_discs(rng, n, radius_px, size, layout, touching_fraction)
    return render_discs(centres, radius_px, size, seed=seed + 1)


def synthetic_homography(
    size: tuple[int, int] = (480, 640), metres_per_px: float = 0.001
) -> np.ndarray:
    """H_table_pixel of an ideal top-down camera over the image centre.

    x = (u - u_c) * s (x to the right, toward the gate), y = -(v - v_c) * s (v points down,
    y up the image), so the map mirrors the pixel axes, as a real top-down camera does.
    """
    H, W = _check_size(size)
    s = float(metres_per_px)
    if not (math.isfinite(s) and s > 0):
        raise InvalidInput(f"metres_per_px must be positive, got {metres_per_px}")
    uc, vc = (W - 1) / 2.0, (H - 1) / 2.0
    return np.array([[s, 0.0, -s * uc], [0.0, -s, s * vc], [0.0, 0.0, 1.0]])
