"""Validated scenes of a batch, laid out for rasterising (``planner.batch``, step 1 and 2).

Every scene gets the single-scene checks in the single-scene order (an invalid one raises
``InvalidScene`` naming its index before any work is done) and the raster geometry of
``outline.outlines_from_particles`` / ``outline.rasterise_discs``: pixel size, origin,
tile size and the centres in tile pixels, for all scenes at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInput, PlannerError
from planner.fourier import check_harmonics, check_samples
from planner.outline import check_centres, check_radius


class InvalidScene(PlannerError):
    """One scene of a batch is invalid.

    Attributes:
        index: position of the scene in the batch (0-based).
        error: the planner's error for that scene alone (also the ``__cause__``).
    """

    def __init__(self, index: int, error: PlannerError) -> None:
        super().__init__(f"scene {index}: {error}")
        self.index = index
        self.error = error


@dataclass(frozen=True, eq=False)
class SceneBatch:
    """Validated scenes, concatenated: S scenes, P particles in all.

    Attributes:
        points: (P, 2) centres, metres, table frame; scene k is ``points[bounds[k]:bounds[k+1]]``.
        bounds: int (S + 1,) offsets of the scenes in ``points``.
        radius: (S,) particle radius per scene, metres.
        harmonics, samples: int (S,) per-scene options.
        resolution: (S,) raster pixel size per scene, metres.
        origin: (S, 2) table position of pixel (0, 0) of each scene's tile, metres.
        size: int (S, 2) tile width and height, pixels.
        radius_px: (S,) particle radius in pixels.
        px: (P, 2) centres in their tile's pixel coordinates (u, v).
    """

    points: np.ndarray
    bounds: np.ndarray
    radius: np.ndarray
    harmonics: np.ndarray
    samples: np.ndarray
    resolution: np.ndarray
    origin: np.ndarray
    size: np.ndarray
    radius_px: np.ndarray
    px: np.ndarray

    @property
    def scene_of(self) -> np.ndarray:
        """int (P,): the scene each particle belongs to."""
        return np.repeat(np.arange(self.radius.size), np.diff(self.bounds))


def _per_scene(value: object, count: int, name: str) -> list[object]:
    if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str | bytes):
        values = list(value)
        if len(values) != count:
            raise InvalidInput(f"{name} must be one value or {count} values, got {len(values)}")
        return values
    return [value] * count


def validate_batch(
    states: Sequence[object],
    radius: object,
    harmonics: object,
    samples: object,
    min_particles: int,
    pixels_per_radius: float,
) -> SceneBatch:
    """Check every scene (the single-scene checks, in its order) and lay out the rasters."""
    if isinstance(min_particles, bool) or not isinstance(min_particles, int) or min_particles < 1:
        raise InvalidInput(f"min_particles must be an integer >= 1, got {min_particles!r}")
    count = len(states)
    if count == 0:
        raise InvalidInput("a batch needs at least one scene, got none")
    radii, hs, ns = (
        _per_scene(radius, count, "radius"),
        _per_scene(harmonics, count, "harmonics"),
        _per_scene(samples, count, "samples"),
    )
    pts, r, h, n = [], np.empty(count), np.empty(count, int), np.empty(count, int)
    for k in range(count):
        try:
            h[k], n[k] = check_harmonics(hs[k]), check_samples(ns[k])
            pts.append(check_centres(states[k], min_particles))
            r[k] = check_radius(radii[k])
        except PlannerError as exc:
            raise InvalidScene(k, exc) from exc
    sizes = np.array([p.shape[0] for p in pts])
    bounds = np.concatenate([[0], np.cumsum(sizes)])
    points = np.concatenate(pts)
    lo = np.minimum.reduceat(points, bounds[:-1], axis=0)
    hi = np.maximum.reduceat(points, bounds[:-1], axis=0)
    # outline.outlines_from_particles and rasterise_discs, for every scene at once
    extent = np.max(hi - lo, axis=1) + 8.0 * r
    res = np.maximum(r / pixels_per_radius, extent / 4096.0)
    margin = 3.0 * r + 4.0 * res
    origin = np.floor((lo - margin[:, None]) / res[:, None]) * res[:, None]
    size = np.ceil((hi + margin[:, None] - origin) / res[:, None]).astype(int) + 1
    r_px = r / res
    for bad in np.nonzero(~(r_px >= 1.0))[0]:
        err = InvalidInput(f"radius_px must be at least 1 pixel, got {r_px[bad]}")
        raise InvalidScene(int(bad), err)
    scene_of = np.repeat(np.arange(count), sizes)
    px = (points - origin[scene_of]) / res[scene_of, None]
    return SceneBatch(points, bounds, r, h, n, res, origin, size, r_px, px)
