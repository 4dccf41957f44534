"""The older segmentation rule: saturated colours of given hues (HSV ranges).

``planner.perception`` uses it when ``SegmentationSettings.colours`` is given instead of the
default difference from the table's colour. (Moved from ``planner.perception``.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from planner.errors import InvalidInput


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


def colour_mask(image_rgb: np.ndarray, colours: tuple[HueRange, ...] | None) -> np.ndarray:
    """uint8 (H, W) mask, 255 where a pixel is in any of the colour classes (None: any hue)."""
    hsv = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2HSV)
    spans = [bounds for colour in colours or (HueRange(),) for bounds in colour.bounds()]
    mask: np.ndarray = cv2.inRange(hsv, *spans[0])
    for lo, hi in spans[1:]:
        cv2.bitwise_or(mask, cv2.inRange(hsv, lo, hi), dst=mask)
    return mask
