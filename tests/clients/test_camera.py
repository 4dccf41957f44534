"""Camera sources: the image directory replays in order and fails loudly at the end."""

from __future__ import annotations

import copy

import cv2
import numpy as np
import pytest

from clients.camera import DirectoryCamera, check_frame, open_camera
from clients.config import parse_config
from clients.errors import CameraFault


def test_directory_replays_in_name_order(tmp_path):
    for i, colour in enumerate([(255, 0, 0), (0, 255, 0)]):
        img = np.zeros((40, 50, 3), np.uint8)
        img[:] = colour
        cv2.imwrite(str(tmp_path / f"f{i}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    (tmp_path / "notes.txt").write_text("ignored")
    cam = DirectoryCamera(tmp_path, np.eye(3))
    a, b = cam.read(), cam.read()
    assert tuple(a.image[0, 0]) == (255, 0, 0) and tuple(b.image[0, 0]) == (0, 255, 0)
    np.testing.assert_array_equal(a.H_table_pixel, np.eye(3))
    with pytest.raises(CameraFault, match="exhausted"):
        cam.read()


def test_directory_errors(tmp_path):
    with pytest.raises(CameraFault, match="not a directory"):
        DirectoryCamera(tmp_path / "nope", np.eye(3))
    with pytest.raises(CameraFault, match="no"):
        DirectoryCamera(tmp_path, np.eye(3))
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    with pytest.raises(CameraFault, match="decode"):
        DirectoryCamera(tmp_path, np.eye(3)).read()


def test_check_frame_rejects_bad_frames():
    check_frame(np.zeros((16, 16, 3), np.uint8))
    for bad in (
        None,
        np.zeros((16, 16, 3)),
        np.zeros((16, 16), np.uint8),
        np.zeros((4, 4, 3), np.uint8),
    ):
        with pytest.raises(CameraFault):
            check_frame(bad)


def test_open_camera_sources(example_dict, tmp_path):
    cfg = parse_config(example_dict)
    with pytest.raises(CameraFault, match="twin backend"):
        open_camera(cfg.camera, None)
    d = copy.deepcopy(example_dict)
    d["camera"].update(source="opencv", device=63, H_table_pixel=np.eye(3).tolist(), timeout_s=0.2)
    with pytest.raises(CameraFault, match="cannot open"):
        open_camera(parse_config(d).camera)
    d["camera"]["source"] = "realsense"
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        with pytest.raises(CameraFault, match="pyrealsense2"):
            open_camera(parse_config(d).camera)


# ---- hostile files in the image directory (issue 20): the planner's guarded decode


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


def _peak_rss_kb() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))


def test_directory_refuses_a_decompression_bomb_before_decoding(tmp_path):
    (tmp_path / "a.png").write_bytes(_png_bomb())
    cam = DirectoryCamera(tmp_path, np.eye(3))
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # reset the peak RSS to the current RSS
    before = _peak_rss_kb()
    with pytest.raises(CameraFault, match="pixels"):
        cam.read()
    assert (_peak_rss_kb() - before) / 1024 < 50


def test_directory_refuses_truncated_and_empty_files(tmp_path):
    img = np.random.default_rng(0).integers(0, 256, size=(60, 80, 3), dtype=np.uint8)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    data = buf.tobytes()
    (tmp_path / "a_truncated.jpg").write_bytes(data[: len(data) * 2 // 3])
    (tmp_path / "b_empty.png").write_bytes(b"")
    (tmp_path / "c_text.jpeg").write_bytes(b"hello, not a JPEG")
    (tmp_path / "d_good.jpg").write_bytes(data)
    cam = DirectoryCamera(tmp_path, np.eye(3))
    # cv2.imread returned a half-grey frame for the truncated JPEG; now it is a fault
    for what in ("truncated", "empty", "first bytes"):
        with pytest.raises(CameraFault, match=what):
            cam.read()
    assert cam.read().image.shape == (60, 80, 3)
