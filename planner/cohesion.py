"""The cohesiveness metric of the spec (the paper's Eq. 3 with the Table I reading).

For contour points p_1..p_n, enclosed area beta and area occupied by particles alpha:

    density      = alpha / beta
    regularity   = sqrt(beta / pi) / mean_i ||p_i - mean(p)||
    cohesiveness = density * regularity

The paper prints sqrt(alpha / pi) in the regularity term, but its own Table I (circle
regularity 1.0 at density 0.5) only holds with sqrt(beta / pi), which the spec fixes.

Range: the paper and the spec call all three fractions in [0, 1]. The raw formulas can
exceed 1 in two situations the metric was not designed for: density > 1 when alpha is
larger than the contour's area (a low-order Fourier contour cutting through the outer
particles, or an ``occupied_area`` supplied larger than the contour), and regularity > 1
when the contour points crowd closer to their mean than a circle of the same area would
(deep inward notches, or polygon vertices bunched on one side). We clip density and
regularity to [0, 1] separately, so that a reported cohesiveness is always exactly
density * regularity and lies in [0, 1]; a clipped factor is logged at debug level.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from planner.errors import DegenerateContour, InvalidInput
from planner.fourier import FourierContour, check_harmonics, check_samples, fit_fourier
from planner.geometry import as_points, signed_area
from planner.outline import check_centres, check_radius, outlines_from_particles

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Cohesion:
    """Cohesion of one group; each field is a fraction in [0, 1] (the paper prints percent).

    Attributes:
        density: alpha / beta, occupied over enclosed area.
        regularity: sqrt(beta / pi) over the mean distance of the contour points from their mean.
        cohesiveness: density * regularity.
    """

    density: float
    regularity: float
    cohesiveness: float

    def to_dict(self) -> dict[str, float]:
        """The spec's JSON form ``{"density", "regularity", "cohesiveness"}``."""
        return {
            "density": self.density,
            "regularity": self.regularity,
            "cohesiveness": self.cohesiveness,
        }


def check_area(value: object, name: str) -> float:
    """Validate a finite, non-negative area and return it as ``float``.

    Raises:
        InvalidInput: not a real number, NaN/inf or negative.
    """
    if isinstance(value, bool):
        raise InvalidInput(f"{name} must be a non-negative number, got {value!r}")
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidInput(f"{name} must be a non-negative number, got {value!r}") from None
    if not math.isfinite(v) or v < 0:
        raise InvalidInput(f"{name} must be finite and >= 0, got {v}")
    return v


def _clip(value: float, name: str) -> float:
    if value > 1.0:
        log.debug("%s %.4f exceeds 1, clipped", name, value)
    return min(max(value, 0.0), 1.0)


def cohesion_metric(points: np.ndarray, beta: float, alpha: float) -> Cohesion:
    """The metric for trusted inputs: points (n, 2), enclosed area beta > 0, alpha >= 0."""
    d = points - points.mean(axis=0)
    spread = float(np.mean(np.sqrt(np.add.reduce(d * d, axis=1))))  # = norm(d, axis=1), bare
    if not (beta > 0 and spread > 0):
        raise DegenerateContour(f"contour has no area or extent (area {beta:g})")
    density = _clip(alpha / beta, "density")
    regularity = _clip(math.sqrt(beta / math.pi) / spread, "regularity")
    return Cohesion(density, regularity, density * regularity)


def cohesion_from_polygon(points: object, occupied_area: object) -> Cohesion:
    """Cohesion of an explicit polygon (its vertices are the p_i, its shoelace area is beta).

    Args:
        points: (n >= 3, 2) vertices in order, any orientation, first not repeated.
        occupied_area: alpha, same units squared.

    Raises:
        InvalidInput: bad shape, NaN/inf, fewer than 3 points, negative area.
        DegenerateContour: the polygon encloses no area.
    """
    pts = as_points(points, "contour", min_points=3)
    alpha = check_area(occupied_area, "occupied_area")
    beta = abs(signed_area(pts))
    scale = float(np.max(np.ptp(pts, axis=0)))
    if not beta > 1e-12 * scale * scale:
        raise DegenerateContour("polygon encloses no area (collinear or repeated points)")
    return cohesion_metric(pts, beta, alpha)


def cohesion_from_fourier(fc: FourierContour, occupied_area: object, samples: int = 64) -> Cohesion:
    """Cohesion of a Fourier contour: p_i = ``fc.sample_uniform(samples)``, beta = ``fc.area``.

    The p_i are equally spaced along the smooth Fourier curve (not uniform in its parameter,
    which follows the arc length of the possibly jagged outline it was fitted to), so the
    regularity reflects the macro shape the N harmonics describe.

    Raises:
        InvalidInput: samples out of range or a bad occupied area.
        DegenerateContour: the contour encloses no area.
    """
    n = check_samples(samples)
    alpha = check_area(occupied_area, "occupied_area")
    if not isinstance(fc, FourierContour):
        raise InvalidInput(f"fc must be a FourierContour, got {type(fc).__name__}")
    return cohesion_metric(fc.sample_uniform(n), fc.area, alpha)


def cohesion_from_particles(
    centres: object, radius: object, harmonics: int = 5, samples: int = 64
) -> Cohesion:
    """Cohesion of the main (largest) group of particles given by centres and radius.

    alpha = (particles in the group) * pi * radius^2; the contour is the spec's expanded
    outline fitted with ``harmonics`` Fourier harmonics and sampled at ``samples`` points.

    Raises:
        InvalidInput: bad centres (shape, NaN/inf), radius, harmonics or samples.
        NoParticlesFound: fewer than 3 particles.
    """
    pts = check_centres(centres, min_particles=3)
    r = check_radius(radius)
    h = check_harmonics(harmonics)
    n = check_samples(samples)
    contour, members = outlines_from_particles(pts, r)[0]
    fc = fit_fourier(contour, h)
    return cohesion_from_fourier(fc, members.size * math.pi * r * r, n)
