"""Checks of a camera frame before perception: its type and shape, and its exposure (a
black or saturated frame shows no particles). (Moved from ``planner.perception``.)
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInput, NoParticlesFound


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


def check_exposure(small: np.ndarray) -> None:
    """Refuse frames that cannot show particles: black, or saturated (overexposed).

    Args:
        small: float32 (h, w, 3) a reduced copy of the frame (block means or samples).

    Raises:
        NoParticlesFound: the frame is (nearly) black, or most of it is clipped at 255.
    """
    if float(small.max()) <= 8.0:
        raise NoParticlesFound("the image is black (every level <= 8): no particle can be seen")
    # the darkest channel of each cell (element-wise: several times a reduction's speed)
    darkest = np.minimum(np.minimum(small[:, :, 0], small[:, :, 1]), small[:, :, 2])
    clipped = np.count_nonzero(darkest >= 250)
    if clipped > 0.5 * small.shape[0] * small.shape[1]:
        raise NoParticlesFound(
            f"the image is saturated ({100 * clipped / (small.shape[0] * small.shape[1]):.0f} % "
            "of it is clipped white): reduce the exposure"
        )
