"""`sheepdog analyze`: JSON with the spec's fields, the overlay, and bad files exit 2."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from planner.synthetic import make_scene_image
from sheepdog.cli import main


@pytest.fixture(scope="module")
def pile_png(tmp_path_factory):
    synthetic = make_scene_image(60, seed=21)
    path = tmp_path_factory.mktemp("img") / "pile.png"
    assert cv2.imwrite(str(path), cv2.cvtColor(synthetic.image, cv2.COLOR_RGB2BGR))
    return path, synthetic


def test_json_output_has_spec_fields(pile_png, capsys):
    path, synthetic = pile_png
    assert main(["analyze", str(path), "--json", "--harmonics", "7"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["main_group"] == 0
    total = sum(g["particle_count"] for g in data["groups"])
    assert abs(total - 60) <= 1
    g = data["groups"][0]
    assert g["fourier"]["harmonics"] == 7
    assert len(g["fourier"]["coefficients"]) == 15
    assert set(g["cohesion"]) == {"density", "regularity", "cohesiveness"}
    for key in ("contour", "area", "occupied_area", "centroid"):
        assert key in g
    assert 0.0 <= g["cohesion"]["cohesiveness"] <= 1.0


def test_summary_and_overlay(pile_png, tmp_path, capsys):
    path, synthetic = pile_png
    out = tmp_path / "sub" / "overlay.png"
    assert main(["analyze", str(path), "--overlay", str(out)]) == 0
    text = capsys.readouterr().out
    assert "group 0 (main)" in text and "cohesiveness" in text
    overlay = cv2.imread(str(out))
    assert overlay is not None and overlay.shape == synthetic.image.shape
    blue = (overlay[:, :, 0] > 200) & (overlay[:, :, 1] < 80) & (overlay[:, :, 2] < 80)
    assert blue.sum() > 100  # the expanded contour is drawn in blue


def test_missing_file_exits_two(tmp_path, capsys):
    assert main(["analyze", str(tmp_path / "nope.png")]) == 2
    assert "not found" in capsys.readouterr().err


@pytest.mark.parametrize("content", [b"", b"\x89PNG\r\n\x1a\n garbage", b"hello world" * 10])
def test_corrupt_file_exits_two(tmp_path, content, capsys):
    path = tmp_path / "bad.png"
    path.write_bytes(content)
    assert main(["analyze", str(path)]) == 2
    assert "bad.png" in capsys.readouterr().err


def test_directory_exits_two(tmp_path):
    assert main(["analyze", str(tmp_path)]) == 2


@pytest.mark.parametrize(
    "extra",
    [
        ["--harmonics", "0"],
        ["--harmonics", "65"],
        ["--samples", "2"],
        ["--harmonics", "x"],
        ["--radius-px", "-3"],
        ["--overlay", "out.gif"],
    ],
)
def test_bad_options_exit_two(pile_png, extra, capsys):
    path, _ = pile_png
    assert main(["analyze", str(path), *extra]) == 2
    assert capsys.readouterr().err


def test_empty_table_exits_one(tmp_path, capsys):
    path = tmp_path / "grey.png"
    cv2.imwrite(str(path), np.full((120, 160, 3), 128, np.uint8))
    assert main(["analyze", str(path), "--json"]) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out) == {"groups": [], "main_group": None}
    assert "no particle" in captured.err


# ---- the guarded decode (issue 20): header and pixel cap before decoding, any import order


def _png_bomb(width: int = 20000, height: int = 20000) -> bytes:
    """A few-KB grey PNG whose header declares ``width`` x ``height`` pixels."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data)
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    idat = zlib.compress(b"\x00" * (width + 1) * 64, 9)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def test_truncated_jpeg_exits_two_instead_of_a_grey_analysis(pile_png, tmp_path, capsys):
    path, _ = pile_png
    ok, buf = cv2.imencode(".jpg", cv2.imread(str(path)))
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(buf.tobytes()[: len(buf) // 2])
    assert main(["analyze", str(cut)]) == 2
    assert "truncated" in capsys.readouterr().err


def test_bomb_is_refused_in_the_cli_process_whatever_imported_cv2_first(tmp_path):
    """``sheepdog.cli`` imports cv2 (through commands/analyze.py) before anything could set
    OPENCV_IO_MAX_IMAGE_PIXELS; the analyze command and the service, both loaded in that
    process, still refuse a bomb from its header without allocating its pixels."""
    import os
    import subprocess
    import sys

    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(_png_bomb())
    code = f"""
import sheepdog.cli  # imports cv2 first, as the installed `sheepdog` command does
def hwm():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
before = hwm()
rc = sheepdog.cli.main(["analyze", {str(bomb)!r}])
try:
    from service.images import decode_image
    from service.errors import InvalidImageError
    try:
        decode_image(open({str(bomb)!r}, "rb").read(), 4096 * 4096)
        service = "decoded"
    except InvalidImageError:
        service = "refused"
except ImportError:  # no service extra
    service = "refused"
print(rc, service, (hwm() - before) // 1024)
"""
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_IO_MAX_IMAGE_PIXELS"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env
    )
    assert out.returncode == 0, out.stderr[-2000:]
    rc, service, grown_mb = out.stdout.split()
    assert rc == "2" and "pixels" in out.stderr
    assert service == "refused"
    assert int(grown_mb) < 50
