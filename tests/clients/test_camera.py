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
