"""How ``planner.perception`` tells particles from the table: its settings, checked.
(Moved from ``planner.perception``, which re-exports it.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.errors import InvalidInput
from planner.hue import HueRange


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
