"""The one guarded image decode: header and pixel cap first, then OpenCV decodes.

Every entry point that turns encoded bytes into pixels (the service's uploads,
``sheepdog analyze``, the robot camera's image directory, calibration images) calls
:func:`decode_image`. The declared size is read from the header (:mod:`planner.image_header`)
and refused past ``max_pixels`` before any pixel buffer exists, so the cap does not depend on
``OPENCV_IO_MAX_IMAGE_PIXELS``, which OpenCV reads once, when ``cv2`` is first imported
(whichever module imported it first). Orientation tags are ignored: pixels stay in the
sensor's frame (u right, v down), the frame homographies are calibrated in.
"""

from __future__ import annotations

import cv2
import numpy as np

from planner.errors import InvalidImage
from planner.image_header import FORMATS, ImageHeader, read_header

#: Default cap on width x height: 4096 x 4096 (a 4K camera frame is 8.3 Mpx).
DEFAULT_MAX_PIXELS = 4096 * 4096
#: Smallest side a frame may have and still show particles.
MIN_SIDE = 8


def check_encoded_image(
    data: bytes, max_pixels: int = DEFAULT_MAX_PIXELS, formats: tuple[str, ...] = FORMATS
) -> ImageHeader:
    """Read the header and apply the caps, decoding nothing.

    Raises:
        UnsupportedImageFormat: not one of ``formats``.
        InvalidImage: empty, corrupt, truncated, smaller than 8x8 or over ``max_pixels``.
    """
    header = read_header(data, formats)
    if header.pixels > max_pixels:
        raise InvalidImage(
            f"the image declares {header.width}x{header.height} = {header.pixels} pixels; "
            f"at most {max_pixels} are accepted"
        )
    if min(header.width, header.height) < MIN_SIDE:
        raise InvalidImage(
            f"the image is {header.width}x{header.height} pixels; "
            f"it must be at least {MIN_SIDE}x{MIN_SIDE}"
        )
    return header


def decode_image(
    data: bytes, max_pixels: int = DEFAULT_MAX_PIXELS, formats: tuple[str, ...] = FORMATS
) -> np.ndarray:
    """Decode PNG/JPEG/BMP bytes into RGB after :func:`check_encoded_image`.

    Args:
        data: the encoded image.
        max_pixels: largest accepted width x height, checked from the header.
        formats: accepted formats (the service takes ``("PNG", "JPEG")``).

    Returns:
        (H, W, 3) uint8 array, RGB, pixel frame (u right, v down); alpha is dropped and
        16-bit samples are scaled to 8 bits.

    Raises:
        UnsupportedImageFormat, InvalidImage: see :func:`check_encoded_image`; also data that OpenCV
            cannot decode, or that decodes to another size than the header declares.
    """
    header = check_encoded_image(data, max_pixels, formats)
    flags = cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION
    try:
        bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags)
    except cv2.error as exc:  # e.g. past OPENCV_IO_MAX_IMAGE_PIXELS
        raise InvalidImage(f"the {header.format} data cannot be decoded: {exc}") from None
    if bgr is None:
        raise InvalidImage(f"the {header.format} data is corrupt: it cannot be decoded")
    if bgr.shape != (header.height, header.width, 3) or bgr.dtype != np.uint8:
        raise InvalidImage(
            f"the {header.format} decoded to {bgr.shape} {bgr.dtype}, but its header "
            f"declares {header.width}x{header.height}"
        )
    return np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
