"""Uploads: header sniffing, pixel cap, decompression bomb, truncated/empty/mislabelled files."""

from __future__ import annotations

import io
import os
import struct

import numpy as np
import pytest
from PIL import Image

from service.errors import InvalidImageError, UnsupportedMediaError
from service.images import decode_image, sniff_image


def _peak_rss_kb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    raise RuntimeError("no VmHWM in /proc/self/status")


def _reset_peak_rss() -> None:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # Linux: reset the peak RSS (VmHWM) to the current RSS


def test_bomb_is_rejected_without_allocating(client, h):
    bomb = h.png_bomb(20000, 20000)
    assert len(bomb) < 100_000
    # the file really declares 20000x20000 (IHDR width/height, read independently)
    assert struct.unpack(">II", bomb[16:24]) == (20000, 20000)
    _reset_peak_rss()
    before = _peak_rss_kb()
    r = client.post("/v1/analyze", files={"image": ("bomb.png", bomb, "image/png")})
    grown_mb = (_peak_rss_kb() - before) / 1024
    assert r.status_code == 422
    assert "pixels" in h.problem_of(r)["detail"]
    assert grown_mb < 50, f"peak RSS grew by {grown_mb:.0f} MB"


def test_pixel_cap_below_pillows_own_limit(make_client, h):
    client = make_client(max_image_pixels=100 * 100)
    png = h.encode(np.full((120, 120, 3), 128, dtype=np.uint8))
    r = client.post("/v1/analyze", files={"image": ("big.png", png, "image/png")})
    assert r.status_code == 422
    assert "14400" in h.problem_of(r)["detail"]


@pytest.mark.parametrize("fmt", ["PNG", "JPEG"])
def test_truncated_images_are_4xx(client, h, fmt):
    rng = np.random.default_rng(0)
    data = h.encode((rng.random((200, 200, 3)) * 255).astype(np.uint8), fmt)
    for cut in (len(data) // 2, 40, 12):
        mime = "image/png" if fmt == "PNG" else "image/jpeg"
        r = client.post("/v1/analyze", files={"image": ("t", data[:cut], mime)})
        assert 400 <= r.status_code < 500, (cut, r.text)
        h.problem_of(r)


def test_empty_and_junk_files_are_4xx(client, h):
    r = client.post("/v1/analyze", files={"image": ("e.png", b"", "image/png")})
    assert r.status_code == 422
    h.problem_of(r)
    r = client.post("/v1/analyze", files={"image": ("x.png", b"not an image", "image/png")})
    assert r.status_code == 415
    h.problem_of(r)


def test_mislabelled_and_unsupported_formats_are_415(client, h):
    img = np.full((40, 40, 3), 128, dtype=np.uint8)
    jpeg = h.encode(img, "JPEG")
    r = client.post("/v1/analyze", files={"image": ("a.png", jpeg, "image/png")})
    assert r.status_code == 415
    assert "labelled" in h.problem_of(r)["detail"]
    gif = h.encode(img, "GIF")
    r = client.post("/v1/analyze", files={"image": ("a.gif", gif, "image/gif")})
    assert r.status_code == 415
    # a generic octet-stream label is fine: the content decides
    r = client.post("/v1/analyze", files={"image": ("a", jpeg, "application/octet-stream")})
    assert r.status_code == 422  # a valid JPEG, but a blank table: no particles
    assert "particle" in h.problem_of(r)["detail"].lower()


def test_multipart_without_image_or_with_bad_fields(client, h):
    r = client.post("/v1/analyze", files={"picture": ("a.png", b"x", "image/png")})
    assert r.status_code == 400
    h.problem_of(r)
    png = h.encode(np.full((40, 40, 3), 128, dtype=np.uint8))
    r = client.post(
        "/v1/analyze", files={"image": ("a.png", png, "image/png")}, data={"harmonics": "five"}
    )
    assert r.status_code == 422
    r = client.post(
        "/v1/analyze", files={"image": ("a.png", png, "image/png")}, data={"harmonics": "99"}
    )
    assert r.status_code == 422
    r = client.post(
        "/v1/analyze", files={"image": ("a.png", png, "image/png")}, data={"colour": "1"}
    )
    assert r.status_code == 422


def test_sniff_and_decode_directly():
    img = (np.arange(30 * 20 * 3) % 251).astype(np.uint8).reshape(30, 20, 3)
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, "PNG")
    header = sniff_image(buf.getvalue(), 10_000, "image/png")
    assert (header.format, header.width, header.height) == ("PNG", 20, 30)
    np.testing.assert_array_equal(decode_image(buf.getvalue(), 10_000), img)
    with pytest.raises(InvalidImageError):
        sniff_image(buf.getvalue(), 599)
    with pytest.raises(UnsupportedMediaError):
        sniff_image(b"GIF89a....", 10_000)


def test_opencv_pixel_cap_is_set_before_cv2_is_imported(h, tmp_path):
    """Importing the service sets OPENCV_IO_MAX_IMAGE_PIXELS, so even a direct cv2.imdecode
    of the bomb (bypassing the Pillow check) refuses it instead of allocating ~400 MB."""
    import subprocess
    import sys

    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(h.png_bomb(20000, 20000))
    code = f"""
import os
import service.app  # sets the variable, then imports the planner (and cv2)
import cv2, numpy as np
assert os.environ["OPENCV_IO_MAX_IMAGE_PIXELS"] == str(4096 * 4096)
def hwm():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
before = hwm()
try:
    img = cv2.imdecode(np.fromfile({str(bomb)!r}, np.uint8), cv2.IMREAD_GRAYSCALE)
except cv2.error:
    img = None
print(img is None, (hwm() - before) // 1024)
"""
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_IO_MAX_IMAGE_PIXELS"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env
    )
    assert out.returncode == 0, out.stderr[-2000:]
    refused, grown_mb = out.stdout.split()
    assert refused == "True"
    assert int(grown_mb) < 50
