"""Uploaded images: sniff the header, enforce the pixel cap, then decode (PNG/JPEG only).

The order matters for decompression bombs: a 389 KB PNG can declare 20000x20000 pixels and
``cv2.imdecode`` would allocate 2.3 GB for it (NOTES.md). Pillow's ``Image.open`` reads only
the header, so the declared size is checked against ``max_pixels`` before any pixel is
decoded; the magic bytes are checked before Pillow sees the data at all. Pixels are then
decoded by Pillow too, which raises on a truncated stream where OpenCV's JPEG reader would
return a half-grey image.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass

import numpy as np
from PIL import Image, UnidentifiedImageError

from service.errors import InvalidImageError, UnsupportedMediaError

_MAGIC = {b"\x89PNG\r\n\x1a\n": "PNG", b"\xff\xd8\xff": "JPEG"}
_MEDIA_TYPES = {"PNG": "image/png", "JPEG": "image/jpeg"}
#: Declared content types accepted for an upload besides the sniffed format's own.
_GENERIC_TYPES = {"", "application/octet-stream"}


@dataclass(frozen=True)
class ImageHeader:
    """What the header of an accepted upload declares.

    Attributes:
        format: ``"PNG"`` or ``"JPEG"``.
        width: pixels.
        height: pixels.
    """

    format: str
    width: int
    height: int


def sniff_image(data: bytes, max_pixels: int, declared_type: str | None = None) -> ImageHeader:
    """Check an upload's magic bytes, header and pixel count without decoding pixels.

    Args:
        data: the uploaded bytes.
        max_pixels: largest accepted width x height.
        declared_type: the part's ``Content-Type`` (``image/png``, ``image/jpeg``, or a generic
            ``application/octet-stream``); another image type than the sniffed one is refused.

    Raises:
        InvalidImageError: empty, a header Pillow cannot read, a zero or oversized pixel count.
        UnsupportedMediaError: not PNG/JPEG, or labelled as another media type than its content.
    """
    if not data:
        raise InvalidImageError("the image is empty (0 bytes); send a PNG or JPEG file")
    fmt = next((f for magic, f in _MAGIC.items() if data.startswith(magic)), None)
    if fmt is None:
        raise UnsupportedMediaError(
            f"the image must be PNG or JPEG; the first bytes {data[:8]!r} are neither"
        )
    declared = (declared_type or "").split(";")[0].strip().lower()
    if declared not in _GENERIC_TYPES and declared != _MEDIA_TYPES[fmt]:
        raise UnsupportedMediaError(
            f"the image is labelled {declared!r} but its content is {fmt} ({_MEDIA_TYPES[fmt]})"
        )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data), formats=[fmt]) as img:
                width, height = img.size
    except Image.DecompressionBombError as exc:
        raise InvalidImageError(
            f"the image declares too many pixels (at most {max_pixels} are accepted): {exc}"
        ) from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise InvalidImageError(f"the {fmt} header is corrupt or truncated: {exc}") from None
    if width <= 0 or height <= 0:
        raise InvalidImageError(f"the image declares {width}x{height} pixels")
    if width * height > max_pixels:
        raise InvalidImageError(
            f"the image declares {width}x{height} = {width * height} pixels; "
            f"at most {max_pixels} are accepted"
        )
    return ImageHeader(fmt, width, height)


def decode_image(data: bytes, max_pixels: int, declared_type: str | None = None) -> np.ndarray:
    """Sniff, then decode an upload into an RGB array.

    Args:
        data: the uploaded bytes (PNG or JPEG).
        max_pixels: largest accepted width x height (checked before decoding).
        declared_type: the part's ``Content-Type``, see :func:`sniff_image`.

    Returns:
        (H, W, 3) uint8 array, RGB channel order, pixel frame (u right, v down).

    Raises:
        InvalidImageError, UnsupportedMediaError: see :func:`sniff_image`; also a truncated
            pixel stream.
    """
    header = sniff_image(data, max_pixels, declared_type)
    try:
        with Image.open(io.BytesIO(data), formats=[header.format]) as img:
            img.load()  # raises on a truncated pixel stream (LOAD_TRUNCATED_IMAGES is off)
            rgb = np.asarray(img.convert("RGB"), dtype=np.uint8)
    except (OSError, SyntaxError, ValueError) as exc:
        raise InvalidImageError(
            f"the {header.format} data is truncated or corrupt "
            f"(header declares {header.width}x{header.height}): {exc}"
        ) from None
    if rgb.shape != (header.height, header.width, 3):
        raise InvalidImageError(
            f"decoded {rgb.shape} but the header declares {header.width}x{header.height}"
        )
    return np.ascontiguousarray(rgb)
