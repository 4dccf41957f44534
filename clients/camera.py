"""Camera sources for the executor: image directory, OpenCV device, the twin, a RealSense.

Each source's ``read()`` returns a :class:`Frame` (RGB uint8 image and its pixel-to-table
homography) or raises CameraFault: no frame within ``timeout_s``, a frame of the wrong
shape or type, or a device that cannot be opened. ``pyrealsense2`` is imported only by
:class:`RealSenseCamera`.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from clients.config import CameraConfig
from clients.errors import CameraFault
from planner.errors import InvalidImage
from planner.image_decode import DEFAULT_MAX_PIXELS, decode_image

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
#: Largest image file the directory source reads, bytes.
MAX_FILE_BYTES = 64 * 1024 * 1024


@dataclass(frozen=True)
class Frame:
    """One camera frame: image (H, W, 3) uint8 RGB; H_table_pixel (3, 3) pixels -> table."""

    image: np.ndarray
    H_table_pixel: np.ndarray


class Camera(Protocol):
    def read(self) -> Frame: ...

    def close(self) -> None: ...


def check_frame(image: object) -> np.ndarray:
    """Return ``image`` if it is a non-empty (H, W, 3) uint8 array, else raise CameraFault."""
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        raise CameraFault(f"camera frame must be a uint8 array, got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) < 16:
        raise CameraFault(f"camera frame must be (H >= 16, W >= 16, 3), got {image.shape}")
    return image


def _with_deadline(fn: Any, timeout_s: float, what: str) -> Any:
    """Run ``fn`` on a daemon thread; CameraFault if it does not return within ``timeout_s``."""
    out: dict[str, Any] = {}

    def run() -> None:
        try:
            out["value"] = fn()
        except Exception as exc:  # handed to the caller
            out["error"] = exc

    t = threading.Thread(target=run, name="camera-read", daemon=True)
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        raise CameraFault(f"{what}: no frame within {timeout_s} s")
    if "error" in out:
        raise CameraFault(f"{what}: {out['error']}") from out["error"]
    return out["value"]


class DirectoryCamera:
    """Replays the images of a directory in name order; CameraFault after the last one.

    Each file goes through the planner's guarded decode (header and ``max_pixels`` checked
    before any pixel is decoded); a bad file is a CameraFault, never a crash.
    """

    def __init__(
        self, path: str | Path, H_table_pixel: np.ndarray, max_pixels: int = DEFAULT_MAX_PIXELS
    ) -> None:
        self._max_pixels = max_pixels
        self._dir = Path(path)
        if not self._dir.is_dir():
            raise CameraFault(f"camera.path {self._dir} is not a directory")
        self._files = sorted(p for p in self._dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self._files:
            raise CameraFault(f"camera.path {self._dir} holds no {IMAGE_SUFFIXES} images")
        self._H = np.asarray(H_table_pixel, dtype=float)
        self._next = 0

    def read(self) -> Frame:
        if self._next >= len(self._files):
            raise CameraFault(f"image directory {self._dir} is exhausted")
        f = self._files[self._next]
        self._next += 1
        try:
            size = f.stat().st_size
            if size > MAX_FILE_BYTES:
                raise CameraFault(f"image {f} has {size} bytes; at most {MAX_FILE_BYTES}")
            rgb = decode_image(f.read_bytes(), self._max_pixels)
        except OSError as exc:
            raise CameraFault(f"cannot read image {f}: {exc.strerror}") from None
        except InvalidImage as exc:
            raise CameraFault(f"cannot decode image {f}: {exc}") from None
        return Frame(check_frame(rgb), self._H)

    def close(self) -> None:
        pass


class OpenCVCamera:
    """A V4L2/UVC device through ``cv2.VideoCapture``."""

    def __init__(self, config: CameraConfig) -> None:
        if config.H_table_pixel is None:
            raise CameraFault("an OpenCV camera needs camera.H_table_pixel")
        self._H = config.H_table_pixel
        self._timeout = config.timeout_s
        cap = cv2.VideoCapture(config.device)
        if not cap.isOpened():
            raise CameraFault(f"cannot open OpenCV camera device {config.device}")
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, config.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, config.height)
        self._cap = cap

    def read(self) -> Frame:
        ok, bgr = _with_deadline(self._cap.read, self._timeout, "OpenCV camera")
        if not ok or bgr is None:
            raise CameraFault("OpenCV camera returned no frame (device lost?)")
        return Frame(check_frame(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)), self._H)

    def close(self) -> None:
        self._cap.release()


class RealSenseCamera:
    """An Intel RealSense (e.g. the paper's D415) colour stream through ``pyrealsense2``."""

    def __init__(self, config: CameraConfig) -> None:
        try:
            import pyrealsense2 as rs
        except ImportError:
            raise CameraFault("camera.source 'realsense' needs pyrealsense2 installed") from None
        if config.H_table_pixel is None:
            raise CameraFault("a RealSense camera needs camera.H_table_pixel")
        self._H = config.H_table_pixel
        self._timeout_ms = int(config.timeout_s * 1000)
        self._pipe = rs.pipeline()
        cfg = rs.config()
        cfg.enable_stream(rs.stream.color, config.width, config.height, rs.format.rgb8, 30)
        try:
            self._pipe.start(cfg)
        except RuntimeError as exc:
            raise CameraFault(f"cannot start the RealSense pipeline: {exc}") from None

    def read(self) -> Frame:
        try:
            frames = self._pipe.wait_for_frames(self._timeout_ms)
        except RuntimeError as exc:
            raise CameraFault(f"RealSense gave no frame: {exc}") from None
        color = frames.get_color_frame()
        if not color:
            raise CameraFault("RealSense frame set has no colour frame")
        return Frame(check_frame(np.asanyarray(color.get_data()).copy()), self._H)

    def close(self) -> None:
        self._pipe.stop()


class TwinCamera:
    """The twin's top-down camera (its own homography, at particle-centre height).

    Rendered on the calling thread: a PyBullet client must not be used from two threads.
    """

    def __init__(self, cell: Any) -> None:
        self._cell = cell

    def read(self) -> Frame:
        try:
            image = self._cell.render()
        except Exception as exc:
            raise CameraFault(f"twin camera: {exc}") from exc
        return Frame(check_frame(np.ascontiguousarray(image)), self._cell.camera.H_table_pixel)

    def close(self) -> None:
        pass


def open_camera(config: CameraConfig, twin_cell: Any = None) -> Camera:
    """The source ``config.source`` names (``twin`` needs the twin backend's cell)."""
    if config.source == "twin":
        if twin_cell is None:
            raise CameraFault("camera.source 'twin' needs the twin backend (a dry run)")
        return TwinCamera(twin_cell)
    if config.source == "directory":
        if config.H_table_pixel is None:
            raise CameraFault("camera.source 'directory' needs camera.H_table_pixel")
        return DirectoryCamera(config.path, config.H_table_pixel)
    if config.source == "opencv":
        return OpenCVCamera(config)
    return RealSenseCamera(config)
