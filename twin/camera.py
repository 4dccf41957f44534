"""The top-down camera: a RealSense D415 colour stream (640x480) looking straight down.

Intrinsics: the D415 datasheet gives the RGB sensor's field of view as 69.4 x 42.5 degrees
(H x V) at 1920x1080 (Intel RealSense D400-Series datasheet, rev. 0.7, 2017; also quoted at
https://pterneas.com/2018/10/10/intel-realsense-coordinate-mapping/). The 640x480 stream is
the 4:3 centre of the sensor scaled by 4/9, so fx = (4/9) * 960 / tan(34.7 deg) = 616.2 px and
fy = (4/9) * 540 / tan(21.25 deg) = 617.2 px, in line with the fx ~ fy ~ 615 px that
librealsense reports for real units. The principal point is the image centre; pixel
coordinates follow the spec: u right, v down, origin at the top-left pixel's centre, so the
centre is (319.5, 239.5).

Mounting: the optical centre ``height_m`` above the table point ``centre_xy``; the image's u
axis is the table's +x (toward the gate), v is -y, so the image is not mirrored.

Homographies: ``homography_at(z)`` maps pixels to table (x, y) of points at height z.
``H_table_pixel`` is the one for particle centres (z = particle centre height), so detected
blob centroids of the spherical candies map to their true table positions; ``H_surface_pixel``
is for the table surface (z = 0).

Rendering: ``render`` draws the frame with ``renderer="raster"`` (default; ``twin.raster``,
a z-buffered numpy/OpenCV rasteriser of the cell's spheres, boxes and cylinders, 15-17x
faster at 140 candies, 7x at 500 or with the arms in view) or ``renderer="tiny"``
(PyBullet's CPU TinyRenderer, the reference and benchmark baseline). Both use this camera's
K and pose; a particle centre lands on the same pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.errors import InvalidConfig, InvalidOption
from twin.raster import SceneRaster

RENDERERS = ("raster", "tiny")
"""Valid ``renderer`` names: the numpy/OpenCV rasteriser, PyBullet's TinyRenderer."""


@dataclass(frozen=True)
class CameraSpec:
    """Camera intrinsics (pixels) and mounting (table frame, metres)."""

    width: int = 640
    height: int = 480
    fx: float = 616.2
    fy: float = 617.2
    cx: float = 319.5
    cy: float = 239.5
    height_m: float = 0.75
    centre_xy: tuple[float, float] = (0.0, 0.0)
    near_m: float = 0.05
    far_m: float = 2.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 16 <= v <= 4096):
                raise InvalidConfig(f"camera {name} must be an int in 16..4096, got {v!r}")
        for name in ("fx", "fy", "height_m", "near_m", "far_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InvalidConfig(f"camera {name} must be positive and finite, got {v!r}")
        if not (math.isfinite(self.cx) and math.isfinite(self.cy)):
            raise InvalidConfig(f"camera principal point must be finite, got {self.cx, self.cy}")
        if not self.near_m < self.height_m < self.far_m:
            raise InvalidConfig(
                f"camera height_m must lie between near_m and far_m, got {self.height_m}"
            )

    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix (3, 3), pixels."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


@dataclass(frozen=True)
class TopDownCamera:
    """A pinhole camera above the table; the geometry the renderer and the homographies share.

    Attributes:
        spec: intrinsics and mounting.
        particle_centre_z_m: height of particle centres above the table, metres.
        renderer: default renderer of ``render``, one of ``RENDERERS``.
    """

    spec: CameraSpec = field(default_factory=CameraSpec)
    particle_centre_z_m: float = 0.0065
    renderer: str = "raster"
    _raster: Any = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        if self.renderer not in RENDERERS:
            raise InvalidConfig(f"renderer must be one of {RENDERERS}, got {self.renderer!r}")

    @property
    def R_cam_table(self) -> np.ndarray:
        """Rotation (3, 3) from table axes to camera (OpenCV) axes."""
        return np.diag([1.0, -1.0, -1.0])

    @property
    def position(self) -> np.ndarray:
        """Optical centre (3,), table frame, metres."""
        return np.array([self.spec.centre_xy[0], self.spec.centre_xy[1], self.spec.height_m])

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (n, 2) of table-frame points (n, 3)."""
        pc = (np.asarray(points, dtype=float) - self.position) @ self.R_cam_table.T
        uvw = pc @ self.spec.K.T
        return uvw[:, :2] / uvw[:, 2:3]

    def homography_at(self, z_m: float) -> np.ndarray:
        """H (3, 3) mapping homogeneous pixels to table (x, y, 1) on the plane z = z_m."""
        R = self.R_cam_table
        M = np.column_stack([R[:, 0], R[:, 1], R[:, 2] * z_m - R @ self.position])
        H = np.linalg.inv(self.spec.K @ M)
        return H / H[2, 2]

    @property
    def H_table_pixel(self) -> np.ndarray:
        """Pixel -> table homography for the plane of particle centres (use for detections)."""
        return self.homography_at(self.particle_centre_z_m)

    @property
    def H_surface_pixel(self) -> np.ndarray:
        """Pixel -> table homography for the table surface z = 0."""
        return self.homography_at(0.0)

    def view_matrix(self) -> list[float]:
        """OpenGL view matrix, column-major (PyBullet's layout)."""
        R = self.R_cam_table
        V = np.eye(4)
        V[:3, :3] = np.diag([1.0, -1.0, -1.0]) @ R  # OpenCV camera axes -> OpenGL axes
        V[:3, 3] = -V[:3, :3] @ self.position
        return V.T.reshape(-1).tolist()

    def projection_matrix(self) -> list[float]:
        """OpenGL projection matrix from the intrinsics, column-major.

        PyBullet's TinyRenderer samples pixel (i, j) at window coordinates (i, j) (not
        i + 0.5) and flips rows, so the principal point enters as 2 cx / W and
        (2 cy + 2) / H; measured against rendered particles this puts the image in the
        spec's pixel frame (origin at the top-left pixel's centre) to within 0.05 px.
        """
        s = self.spec
        n, f = s.near_m, s.far_m
        P = np.zeros((4, 4))
        P[0, 0] = 2 * s.fx / s.width
        P[0, 2] = 1 - 2 * s.cx / s.width
        P[1, 1] = 2 * s.fy / s.height
        P[1, 2] = (2 * s.cy + 2) / s.height - 1
        P[2, 2] = -(f + n) / (f - n)
        P[2, 3] = -2 * f * n / (f - n)
        P[3, 2] = -1.0
        return P.T.reshape(-1).tolist()

    def render(self, client, renderer: str | None = None) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of the client's scene.

        Args:
            client: the cell's ``BulletClient``.
            renderer: ``"raster"`` (``twin.raster.SceneRaster``, its static layer cached in
                this camera) or ``"tiny"`` (PyBullet's CPU TinyRenderer, no shadows, no
                segmentation mask); None uses ``self.renderer``.

        Raises:
            InvalidOption: an unknown renderer name.
        """
        name = self.renderer if renderer is None else renderer
        if name == "raster":
            if self._raster is None:
                object.__setattr__(self, "_raster", SceneRaster(self))
            return self._raster.render(client)
        if name != "tiny":
            raise InvalidOption(f"renderer must be one of {RENDERERS}, got {name!r}")
        s = self.spec
        _, _, rgba, _, _ = client.getCameraImage(
            s.width,
            s.height,
            viewMatrix=self.view_matrix(),
            projectionMatrix=self.projection_matrix(),
            shadow=0,
            lightDirection=[0.2, 0.1, 1.0],
            renderer=client.ER_TINY_RENDERER,
            flags=client.ER_NO_SEGMENTATION_MASK,
        )
        img = np.asarray(rgba, dtype=np.uint8).reshape(s.height, s.width, 4)
        return np.ascontiguousarray(img[:, :, :3])
