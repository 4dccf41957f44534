"""Uploaded images: the planner's guarded decode, with the service's media-type rules.

``planner.image_decode.decode_image`` reads the header first and refuses a declared size
past ``max_pixels`` before any pixel buffer exists (a 389 KB PNG can declare 20000x20000
pixels, 2.3 GB decoded; NOTES.md), checks that the stream is complete, then decodes. Here
its errors become problem answers: a format other than PNG/JPEG, or a part labelled as
another media type than its content, is 415; anything else wrong with the bytes is 422.
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidImage, UnsupportedImageFormat
from planner.image_decode import check_encoded_image
from planner.image_decode import decode_image as planner_decode
from planner.image_header import ImageHeader, sniff_format
from service.errors import InvalidImageError, UnsupportedMediaError

#: The formats an upload may have.
FORMATS = ("PNG", "JPEG")
_MEDIA_TYPES = {"PNG": "image/png", "JPEG": "image/jpeg"}
#: Declared content types accepted for an upload besides the sniffed format's own.
_GENERIC_TYPES = {"", "application/octet-stream"}


def _check_label(data: bytes, declared_type: str | None) -> None:
    fmt = sniff_format(data)
    declared = (declared_type or "").split(";")[0].strip().lower()
    if fmt in _MEDIA_TYPES and declared not in _GENERIC_TYPES and declared != _MEDIA_TYPES[fmt]:
        raise UnsupportedMediaError(
            f"the image is labelled {declared!r} but its content is {fmt} ({_MEDIA_TYPES[fmt]})"
        )


def sniff_image(data: bytes, max_pixels: int, declared_type: str | None = None) -> ImageHeader:
    """Check an upload's magic bytes, label, header and pixel count without decoding pixels.

    Raises:
        InvalidImageError: empty, corrupt or truncated, under 8x8, or over ``max_pixels``.
        UnsupportedMediaError: not PNG/JPEG, or labelled as another media type than its content.
    """
    _check_label(data, declared_type)
    try:
        return check_encoded_image(data, max_pixels, FORMATS)
    except UnsupportedImageFormat as exc:
        raise UnsupportedMediaError(str(exc)) from None
    except InvalidImage as exc:
        raise InvalidImageError(str(exc)) from None


def decode_image(data: bytes, max_pixels: int, declared_type: str | None = None) -> np.ndarray:
    """Sniff, then decode an upload into an RGB array (H, W, 3) uint8, pixel frame.

    Raises:
        InvalidImageError, UnsupportedMediaError: see :func:`sniff_image`.
    """
    _check_label(data, declared_type)
    try:
        return planner_decode(data, max_pixels, FORMATS)
    except UnsupportedImageFormat as exc:
        raise UnsupportedMediaError(str(exc)) from None
    except InvalidImage as exc:
        raise InvalidImageError(str(exc)) from None
