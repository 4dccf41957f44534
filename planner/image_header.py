"""What an encoded image declares, read from its header alone (PNG, JPEG, BMP; no pixels).

A few hundred bytes of PNG can declare 20000 x 20000 pixels, and a decoder allocates the
whole raster before it finds out the data is missing (2.3 GB, NOTES.md). Reading the
header first lets a caller refuse the image before any allocation. :func:`read_header`
also checks that the stream is complete: a PNG reaches its ``IEND`` chunk, a JPEG's scan
is followed by its end-of-image marker, a BMP holds every row it declares (OpenCV's JPEG
reader would otherwise return a half-grey image for a truncated file).

Pure standard library (``struct``, ``zlib``): safe to use from every layer.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

from planner.errors import InvalidImage, UnsupportedImageFormat

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JPEG_SOI = b"\xff\xd8\xff"
#: The formats :func:`read_header` understands.
FORMATS = ("PNG", "JPEG", "BMP")
#: Largest width or height any of these formats can state that decoders accept.
MAX_SIDE = 2**31 - 1

# PNG colour type -> allowed bit depths (PNG spec, table 11.1)
_PNG_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
# JPEG start-of-frame markers (baseline, extended, progressive, lossless; Huffman/arithmetic)
# (0xC0..0xCF except DHT 0xC4, JPG 0xC8 and DAC 0xCC)
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
# markers that stand alone (no length field): TEM, RST0..7
_JPEG_STANDALONE = frozenset({0x01, *range(0xD0, 0xD8)})


@dataclass(frozen=True)
class ImageHeader:
    """What an image's header declares.

    Attributes:
        format: ``"PNG"``, ``"JPEG"`` or ``"BMP"``.
        width: pixels (u axis).
        height: pixels (v axis).
    """

    format: str
    width: int
    height: int

    @property
    def pixels(self) -> int:
        """width x height."""
        return self.width * self.height


def sniff_format(data: bytes) -> str | None:
    """The format named by the magic bytes, or None."""
    if data.startswith(PNG_SIGNATURE):
        return "PNG"
    if data.startswith(JPEG_SOI):
        return "JPEG"
    if data.startswith(b"BM"):
        return "BMP"
    return None


def read_header(data: bytes, formats: tuple[str, ...] = FORMATS) -> ImageHeader:
    """Read and check an encoded image's header; decode no pixel.

    Args:
        data: the encoded image.
        formats: the formats accepted (a subset of :data:`FORMATS`).

    Returns:
        The declared format and size.

    Raises:
        UnsupportedImageFormat: the magic bytes name none of ``formats``.
        InvalidImage: empty, a corrupt or truncated header, a zero size, or a stream that
            ends before its data does.
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise InvalidImage(f"image data must be bytes, got {type(data).__name__}")
    data = bytes(data)
    if not data:
        raise InvalidImage("the image is empty (0 bytes)")
    fmt = sniff_format(data)
    if fmt is None or fmt not in formats:
        raise UnsupportedImageFormat(
            f"the image must be {' or '.join(formats)}; its first bytes {data[:8]!r} "
            + ("are none of them" if fmt is None else f"are {fmt}")
        )
    header = {"PNG": _png, "JPEG": _jpeg, "BMP": _bmp}[fmt](data)
    if not (1 <= header.width <= MAX_SIDE and 1 <= header.height <= MAX_SIDE):
        raise InvalidImage(f"the {fmt} header declares {header.width}x{header.height} pixels")
    return header


def _png(data: bytes) -> ImageHeader:
    if len(data) < 33:
        raise InvalidImage(f"the PNG is truncated: {len(data)} bytes end inside its header")
    length, kind = struct.unpack(">I4s", data[8:16])
    body, crc = data[16:29], struct.unpack(">I", data[29:33])[0]
    if length != 13 or kind != b"IHDR":
        raise InvalidImage(f"the PNG's first chunk must be a 13-byte IHDR, got {kind!r} ({length})")
    if zlib.crc32(kind + body) & 0xFFFFFFFF != crc:
        raise InvalidImage("the PNG header (IHDR) fails its CRC: the file is corrupt")
    fields = struct.unpack(">IIBBBBB", body)
    width, height, depth, colour, compression, filtering, interlace = fields
    if depth not in _PNG_DEPTHS.get(colour, ()) or compression or filtering or interlace > 1:
        raise InvalidImage(
            f"the PNG header is invalid (colour type {colour}, bit depth {depth}, "
            f"compression {compression}, filter {filtering}, interlace {interlace})"
        )
    # walk the chunks to IEND: a stream cut short, or junk after the header, fails here
    offset, seen_idat = 33, False
    while True:
        if offset + 12 > len(data):
            raise InvalidImage("the PNG is truncated: it ends before its IEND chunk")
        length, kind = struct.unpack(">I4s", data[offset : offset + 8])
        if length > 2**31 - 1 or not kind.isalpha():
            raise InvalidImage(f"the PNG is corrupt: bad chunk {kind!r} at byte {offset}")
        offset += 12 + length
        if offset > len(data):
            raise InvalidImage(f"the PNG is truncated inside its {kind.decode()} chunk")
        seen_idat = seen_idat or kind == b"IDAT"
        if kind == b"IEND":
            break
    if not seen_idat:
        raise InvalidImage("the PNG holds no image data (no IDAT chunk)")
    return ImageHeader("PNG", width, height)


def _jpeg(data: bytes) -> ImageHeader:
    i, n = 2, len(data)
    frame: tuple[int, int] | None = None
    while True:
        if i >= n or data[i] != 0xFF:
            raise InvalidImage(
                f"the JPEG is truncated or corrupt: no marker at byte {i} before its start of scan"
            )
        while i < n and data[i] == 0xFF:  # fill bytes
            i += 1
        if i >= n:
            raise InvalidImage("the JPEG is truncated: it ends inside a marker")
        marker = data[i]
        i += 1
        if marker in _JPEG_STANDALONE:
            continue
        if marker in (0xD8, 0xD9):
            raise InvalidImage(f"the JPEG is corrupt: marker 0x{marker:02X} before its scan")
        if i + 2 > n:
            raise InvalidImage("the JPEG is truncated: it ends inside a segment length")
        (length,) = struct.unpack(">H", data[i : i + 2])
        if length < 2 or i + length > n:
            raise InvalidImage(f"the JPEG is truncated inside segment 0x{marker:02X}")
        segment = data[i + 2 : i + length]
        i += length
        if marker in _JPEG_SOF:
            if len(segment) < 6:
                raise InvalidImage("the JPEG's frame header is too short")
            height, width = struct.unpack(">HH", segment[1:5])
            components = segment[5]
            if height == 0:
                raise UnsupportedImageFormat("JPEGs that state their height after the scan (DNL)")
            if components not in (1, 3, 4):
                raise InvalidImage(f"the JPEG frame has {components} components (1, 3 or 4)")
            frame = (width, height)
        elif marker == 0xDA:  # start of scan: the entropy-coded data follows
            if frame is None:
                raise InvalidImage("the JPEG is corrupt: a scan before its frame header")
            # inside entropy-coded data every 0xFF is stuffed (FF 00) or a marker, so FF D9
            # can only be the end-of-image marker
            if data.rfind(b"\xff\xd9", i) < 0:
                raise InvalidImage("the JPEG is truncated: no end-of-image marker after its scan")
            return ImageHeader("JPEG", frame[0], frame[1])


def _bmp(data: bytes) -> ImageHeader:
    if len(data) < 26:
        raise InvalidImage(f"the BMP is truncated: {len(data)} bytes end inside its header")
    pixel_offset, dib = struct.unpack("<II", data[10:18])
    if dib == 12:  # BITMAPCOREHEADER
        width, height, _planes, bpp = struct.unpack("<HHHH", data[18:26])
        compression = 0
    elif dib >= 40 and len(data) >= 34:
        width, height, _planes, bpp, compression = struct.unpack("<iiHHI", data[18:34])
        height = abs(height)  # negative: rows stored top-down
    else:
        raise InvalidImage(f"the BMP header is corrupt (DIB header of {dib} bytes)")
    if bpp not in (1, 4, 8, 16, 24, 32):
        raise InvalidImage(f"the BMP declares {bpp} bits per pixel")
    if compression in (0, 3) and width > 0:  # uncompressed rows: every one must be there
        row = (bpp * width + 31) // 32 * 4
        if pixel_offset + row * height > len(data):
            raise InvalidImage(
                f"the BMP is truncated: {width}x{height} pixels need "
                f"{pixel_offset + row * height} bytes, the file has {len(data)}"
            )
    return ImageHeader("BMP", width, height)
