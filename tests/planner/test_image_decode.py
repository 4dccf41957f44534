"""The one guarded image decode: header and pixel cap before any decode; hostile bytes.

PNGs here are written by a minimal encoder in this file (zlib + struct, filter type 0), so
the decoded pixels are checked against an encoding OpenCV did not make.
"""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import zlib

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidImage, PlannerError, UnsupportedImageFormat
from planner.image_decode import DEFAULT_MAX_PIXELS, check_encoded_image, decode_image
from planner.image_header import read_header


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_rgb(image: np.ndarray) -> bytes:
    """An 8-bit RGB PNG of ``image`` (H, W, 3), every row with filter type 0."""
    h, w, _ = image.shape
    raw = b"".join(b"\x00" + image[v].tobytes() for v in range(h))
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", ihdr)
        + _chunk(b"IDAT", zlib.compress(raw))
        + _chunk(b"IEND", b"")
    )


def png_bomb(width: int = 20000, height: int = 20000) -> bytes:
    """A few-KB grey PNG whose header declares ``width`` x ``height`` pixels."""
    comp = zlib.compressobj(9)
    row = b"\x00" * (width + 1)
    idat = b"".join(comp.compress(row) for _ in range(64)) + comp.flush()
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")
    )


def jpeg(image: np.ndarray, quality: int = 90) -> bytes:
    ok, buf = cv2.imencode(".jpg", image[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return buf.tobytes()


def jpeg_bomb(width: int = 60000, height: int = 60000) -> bytes:
    """A small real JPEG whose frame header (SOF0) is rewritten to declare a huge size."""
    data = bytearray(jpeg(np.full((16, 16, 3), 128, np.uint8)))
    sof = data.find(b"\xff\xc0")
    assert sof > 0
    # SOF0: FF C0, length (2), precision (1), height (2), width (2)
    data[sof + 5 : sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def _random_image(h: int = 48, w: int = 64, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(h, w, 3), dtype=np.uint8)


def test_png_decodes_to_its_pixels():
    img = _random_image()
    np.testing.assert_array_equal(decode_image(png_rgb(img)), img)
    assert read_header(png_rgb(img)).pixels == 48 * 64


def test_jpeg_and_bmp_decode_to_their_size_and_colours():
    img = np.zeros((40, 60, 3), np.uint8)
    img[:, :, 0] = 200  # pure red in RGB
    out = decode_image(jpeg(img))
    assert out.shape == (40, 60, 3) and out.dtype == np.uint8
    assert np.abs(out.astype(int) - img).max() <= 8  # lossy, but red stays red
    ok, bmp = cv2.imencode(".bmp", img[:, :, ::-1])
    np.testing.assert_array_equal(decode_image(bmp.tobytes()), img)


@pytest.mark.parametrize("bomb", [png_bomb(), jpeg_bomb(), png_bomb(1, 2**31 - 1)])
def test_huge_declared_sizes_are_refused_from_the_header(bomb):
    assert len(bomb) < 100_000
    with pytest.raises(InvalidImage, match="pixels"):
        decode_image(bomb)


def test_pixel_cap_is_the_callers():
    data = png_rgb(_random_image(30, 20))
    assert check_encoded_image(data, 600).pixels == 600
    with pytest.raises(InvalidImage, match="at most 599"):
        decode_image(data, max_pixels=599)


def test_empty_junk_tiny_and_wrong_types():
    with pytest.raises(InvalidImage, match="empty"):
        decode_image(b"")
    with pytest.raises(UnsupportedImageFormat):
        decode_image(b"not an image at all")
    with pytest.raises(UnsupportedImageFormat):
        decode_image(b"GIF89a\x01\x00\x01\x00\x00\x00\x00;")
    ok, bmp = cv2.imencode(".bmp", np.zeros((16, 16, 3), np.uint8))
    with pytest.raises(UnsupportedImageFormat, match="PNG or JPEG"):
        decode_image(bmp.tobytes(), formats=("PNG", "JPEG"))
    with pytest.raises(InvalidImage, match="at least 8x8"):
        decode_image(png_rgb(_random_image(1, 1)))
    with pytest.raises(InvalidImage, match="bytes"):
        decode_image("a path, not bytes")  # type: ignore[arg-type]


def test_corrupt_png_header_fails_its_crc():
    data = bytearray(png_rgb(_random_image()))
    data[18] ^= 0x01  # a bit of the width, IHDR's CRC no longer matches
    with pytest.raises(InvalidImage, match="CRC"):
        decode_image(bytes(data))


def _formats():
    ok, bmp = cv2.imencode(".bmp", _random_image(20, 24, 3)[:, :, ::-1])
    return {
        "png": png_rgb(_random_image(20, 24, 1)),
        "jpeg": jpeg(_random_image(20, 24, 2)),
        "bmp": bmp.tobytes(),
    }


ENCODED = _formats()


@pytest.mark.parametrize("fmt", sorted(ENCODED))
def test_every_truncation_is_refused(fmt):
    """Cut anywhere, the stream is refused: never a partly grey image."""
    data = ENCODED[fmt]
    decode_image(data)  # whole: fine
    for cut in range(len(data)):
        with pytest.raises(InvalidImage):
            decode_image(data[:cut])


@settings(max_examples=300)
@given(
    prefix=st.sampled_from([b"", b"\x89PNG\r\n\x1a\n", b"\xff\xd8\xff", b"BM"]),
    body=st.binary(max_size=300),
)
def test_random_bytes_raise_planner_errors_only(prefix, body):
    with pytest.raises(PlannerError):
        decode_image(prefix + body)


@settings(max_examples=200)
@given(data=st.data())
def test_corrupted_bytes_never_crash(data):
    """Flip bytes of a valid image: a planner error or an image of the size its (possibly
    corrupted) header declares, within the pixel cap (a flipped byte in a JPEG's frame
    header can declare 276 rows instead of 20: that is then the image's size)."""
    raw = bytearray(ENCODED[data.draw(st.sampled_from(sorted(ENCODED)))])
    for _ in range(data.draw(st.integers(1, 4))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    try:
        out = decode_image(bytes(raw))
    except PlannerError:
        return
    header = read_header(bytes(raw))
    assert out.shape == (header.height, header.width, 3) and out.dtype == np.uint8
    assert header.pixels <= DEFAULT_MAX_PIXELS


def _peak_rss_of(code: str, env_drop: str = "OPENCV_IO_MAX_IMAGE_PIXELS") -> tuple[str, int]:
    env = {k: v for k, v in os.environ.items() if k != env_drop}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env
    )
    assert out.returncode == 0, out.stderr[-2000:]
    verdict, grown = out.stdout.split()
    return verdict, int(grown)


_HWM = """
def hwm():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
"""


@pytest.mark.parametrize("which", ["png", "jpeg"])
def test_cap_holds_when_cv2_is_imported_first(tmp_path, which):
    """OpenCV reads OPENCV_IO_MAX_IMAGE_PIXELS only at its import: with cv2 imported before
    anything of ours, and the variable unset, the guarded decode still refuses the bomb."""
    bomb = tmp_path / "bomb"
    bomb.write_bytes(png_bomb() if which == "png" else jpeg_bomb(20000, 20000))
    code = f"""
import cv2  # first: OpenCV's own cap stays its default (2**30 pixels)
import os
{_HWM}
from planner.errors import InvalidImage
from planner.image_decode import decode_image
data = open({str(bomb)!r}, "rb").read()
before = hwm()
try:
    decode_image(data)
    verdict = "decoded"
except InvalidImage:
    verdict = "refused"
print(verdict, (hwm() - before) // 1024)
"""
    verdict, grown_mb = _peak_rss_of(code)
    assert verdict == "refused"
    assert grown_mb < 50


def test_backstop_cap_matches_the_decode_default():
    code = "import planner, os; print(os.environ['OPENCV_IO_MAX_IMAGE_PIXELS'], 0)"
    cap, _ = _peak_rss_of(code)
    assert int(cap) == DEFAULT_MAX_PIXELS
