"""Pixel <-> table-plane homography (the spec's ``H_table_pixel``).

``H_table_pixel`` (3, 3) maps homogeneous pixel coordinates (u, v, 1) (u right, v down,
origin at the top-left pixel centre) to homogeneous table-plane coordinates (x, y, w),
metres in the table frame. It is fitted from four or more marker correspondences with the
normalised direct linear transform (Hartley & Zisserman, *Multiple View Geometry*, 2nd ed.,
Alg. 4.2): each set of points is translated to its centroid and scaled to mean distance
sqrt(2) before the SVD, which keeps the fit well conditioned for pixel-sized numbers.

Lens distortion (``LensDistortion``, Brown-Conrady k1, k2, p1, p2) is part of the
calibration (``CameraCalibration``): detected pixels are undistorted before the homography.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from planner.errors import InvalidInput
from planner.geometry import as_points
from planner.workspace import Workspace


def _normaliser(pts: np.ndarray) -> np.ndarray:
    """Similarity T (3, 3) moving pts to centroid 0 and mean distance sqrt(2)."""
    centre = pts.mean(axis=0)
    spread = float(np.mean(np.linalg.norm(pts - centre, axis=1)))
    s = np.sqrt(2.0) / spread
    return np.array([[s, 0.0, -s * centre[0]], [0.0, s, -s * centre[1]], [0.0, 0.0, 1.0]])


def _check_general_position(pts: np.ndarray, name: str) -> None:
    """At least 4 points, not all on one line (and not all coincident)."""
    centred = pts - pts.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[0] == 0.0 or sv[1] <= 1e-9 * sv[0]:
        raise InvalidInput(f"{name} are collinear or coincident: a homography needs them spread")


def fit_homography(pixel_pts: object, table_pts: object) -> np.ndarray:
    """Fit ``H_table_pixel`` from n >= 4 correspondences (least squares for n > 4).

    Args:
        pixel_pts: (n, 2) marker positions in the image, pixels.
        table_pts: (n, 2) the same markers on the table, metres, table frame.

    Returns:
        H (3, 3) with H[2, 2] = 1, mapping pixels to the table plane.

    Raises:
        InvalidInput: shapes differ, fewer than 4 points, NaN/inf, collinear or otherwise
            degenerate points (no unique homography).
    """
    px = as_points(pixel_pts, "pixel_pts", min_points=4)
    tb = as_points(table_pts, "table_pts", min_points=4)
    if px.shape != tb.shape:
        raise InvalidInput(
            f"pixel_pts and table_pts must have the same shape, got {px.shape} and {tb.shape}"
        )
    _check_general_position(px, "pixel_pts")
    _check_general_position(tb, "table_pts")
    Tp, Tt = _normaliser(px), _normaliser(tb)
    a = np.column_stack([px, np.ones(len(px))]) @ Tp.T
    b = np.column_stack([tb, np.ones(len(tb))]) @ Tt.T
    rows = []
    for (u, v, _), (x, y, _) in zip(a, b, strict=True):
        rows.append([-u, -v, -1.0, 0.0, 0.0, 0.0, x * u, x * v, x])
        rows.append([0.0, 0.0, 0.0, -u, -v, -1.0, y * u, y * v, y])
    _, sv, vt = np.linalg.svd(np.array(rows))
    if sv.size >= 8 and sv[7] <= 1e-10 * sv[0]:
        raise InvalidInput(
            "correspondences are degenerate (three or more of four points on one line?)"
        )
    Hn = vt[-1].reshape(3, 3)
    H = np.linalg.inv(Tt) @ Hn @ Tp
    if not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12 * np.abs(H).max():
        raise InvalidInput("correspondences give no usable homography")
    return check_homography(H / H[2, 2], "fitted homography")


def check_homography(H: object, name: str = "H_table_pixel") -> np.ndarray:
    """Validate a (3, 3) finite, invertible homography and return it as float array.

    Raises:
        InvalidInput: wrong shape, NaN/inf or singular.
    """
    try:
        arr = np.array(H, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput(f"{name} must be a (3, 3) numeric array") from None
    if arr.shape != (3, 3):
        raise InvalidInput(f"{name} must have shape (3, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} holds NaN or inf")
    if abs(np.linalg.det(arr)) <= 1e-12 * float(np.abs(arr).max()) ** 3:
        raise InvalidInput(f"{name} is singular")
    return arr


def _apply(H: np.ndarray, pts: np.ndarray, name: str) -> np.ndarray:
    hom = np.column_stack([pts, np.ones(len(pts))]) @ H.T
    w = hom[:, 2]
    if np.any(np.abs(w) <= 1e-12 * np.abs(hom[:, :2]).max(initial=1.0)):
        raise InvalidInput(f"{name}: a point maps to infinity (on the homography's horizon)")
    return hom[:, :2] / w[:, None]


def pixels_to_table(H_table_pixel: object, pts: object) -> np.ndarray:
    """Map (n, 2) pixel points to the table frame (metres).

    Raises:
        InvalidInput: bad homography or points, or a point on the horizon line.
    """
    H = check_homography(H_table_pixel)
    return _apply(H, as_points(pts, "pixel points"), "pixels_to_table")


def table_to_pixels(H_table_pixel: object, pts: object) -> np.ndarray:
    """Map (n, 2) table points (metres) to pixels with the inverse of ``H_table_pixel``.

    Raises:
        InvalidInput: bad homography or points, or a point on the horizon line.
    """
    H = check_homography(H_table_pixel)
    return _apply(np.linalg.inv(H), as_points(pts, "table points"), "table_to_pixels")


def area_scale(H_table_pixel: np.ndarray, pixel: np.ndarray) -> float:
    """|det J| of the pixel -> table map at ``pixel`` (2,): table m^2 per pixel^2 there."""
    H = H_table_pixel
    u, v = float(pixel[0]), float(pixel[1])
    w = H[2, 0] * u + H[2, 1] * v + H[2, 2]
    x = (H[0, 0] * u + H[0, 1] * v + H[0, 2]) / w
    y = (H[1, 0] * u + H[1, 1] * v + H[1, 2]) / w
    J = np.array(
        [
            [(H[0, 0] - x * H[2, 0]) / w, (H[0, 1] - x * H[2, 1]) / w],
            [(H[1, 0] - y * H[2, 0]) / w, (H[1, 1] - y * H[2, 1]) / w],
        ]
    )
    return float(abs(np.linalg.det(J)))


@dataclass(frozen=True)
class LensDistortion:
    """Brown-Conrady lens distortion (OpenCV's model with k3 = 0), dimensionless.

    A point at normalised ideal coordinates (x, y) = ((u - cx) / fx, (v - cy) / fy), with
    r^2 = x^2 + y^2, is seen at x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2) and
    y (1 + k1 r^2 + k2 r^4) + p1 (r^2 + 2 y^2) + 2 p2 x y (Brown 1966; OpenCV's
    ``projectPoints``). All zero is an ideal pinhole.
    """

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "p1", "p2"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and abs(v) <= 1.0):
                raise InvalidInput(
                    f"distortion {name} must be finite with |{name}| <= 1, got {v!r}"
                )

    @property
    def coefficients(self) -> np.ndarray:
        """OpenCV's distortion vector (k1, k2, p1, p2)."""
        return np.array([self.k1, self.k2, self.p1, self.p2], dtype=float)

    @property
    def is_ideal(self) -> bool:
        """True when every coefficient is zero (no distortion)."""
        return not any((self.k1, self.k2, self.p1, self.p2))


def _check_K(K: object) -> np.ndarray:
    arr = np.asarray(K, dtype=float)
    if arr.shape != (3, 3) or not np.all(np.isfinite(arr)) or arr[0, 0] <= 0 or arr[1, 1] <= 0:
        raise InvalidInput(f"K must be a finite (3, 3) intrinsic matrix with fx, fy > 0, got {K!r}")
    return arr


def distort_pixels(K: object, distortion: LensDistortion, pts: object) -> np.ndarray:
    """Where a lens with ``distortion`` shows ideal (pinhole) pixels ``pts`` (n, 2)."""
    Km = _check_K(K)
    p = as_points(pts, "pixel points")
    x = (p[:, 0] - Km[0, 2]) / Km[0, 0]
    y = (p[:, 1] - Km[1, 2]) / Km[1, 1]
    d = distortion
    r2 = x * x + y * y
    radial = 1.0 + d.k1 * r2 + d.k2 * r2 * r2
    xd = x * radial + 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x)
    yd = y * radial + d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y
    return np.column_stack([xd * Km[0, 0] + Km[0, 2], yd * Km[1, 1] + Km[1, 2]])


def undistort_pixels(K: object, distortion: LensDistortion, pts: object) -> np.ndarray:
    """Ideal (pinhole) pixels (n, 2) of pixels ``pts`` seen through ``distortion`` (the
    inverse of ``distort_pixels``, OpenCV's iterative ``undistortPoints`` with P = K)."""
    Km = _check_K(K)
    p = as_points(pts, "pixel points")
    if distortion.is_ideal:
        return p.copy()
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
    out = cv2.undistortPoints(
        p.reshape(-1, 1, 2), Km, distortion.coefficients, None, None, Km, criteria
    )
    return np.asarray(out, dtype=float).reshape(-1, 2)


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """What the loop knows about its camera: intrinsics, lens distortion and the homography.

    Attributes:
        H_table_pixel: (3, 3) ideal (undistorted) pixels -> table (x, y), metres.
        K: (3, 3) intrinsic matrix, pixels.
        distortion: the lens's distortion (zero for an ideal camera).
    """

    H_table_pixel: np.ndarray
    K: np.ndarray
    distortion: LensDistortion = LensDistortion()

    def to_table(self, pts: object) -> np.ndarray:
        """Table points (n, 2), metres, of image pixels (n, 2): undistorted, then mapped."""
        p = as_points(pts, "pixel points")
        if not self.distortion.is_ideal:
            p = undistort_pixels(self.K, self.distortion, p)
        return pixels_to_table(self.H_table_pixel, p)

    def to_image(self, pts: object) -> np.ndarray:
        """Image pixels (n, 2) of table points (n, 2), metres (inverse of ``to_table``)."""
        p = table_to_pixels(self.H_table_pixel, pts)
        return p if self.distortion.is_ideal else distort_pixels(self.K, self.distortion, p)


REGION_INSET_M = 0.003
"""How far (metres) the table region is shrunk inside the table's edges."""
GATE_STRIP = 128
"""``table_region``'s value on the gate's opening beyond the table's edge: a particle seen
on the table may reach into it; what lies there alone (the box's floor, delivered candies)
is no particle (``planner.perception`` drops it)."""


def table_region(
    calibration: CameraCalibration | np.ndarray, workspace: Workspace, shape: tuple[int, int]
) -> np.ndarray:
    """uint8 (H, W) mask of the table top in the image, shrunk by ``REGION_INSET_M`` (the
    calibration maps the plane of particle centres, where the table's edge appears a few
    pixels farther out than on the table's surface; the floor must stay outside), without
    the walls' footprints (widened by the same inset, also past a wall's ends: a particle
    pressed against a wall's end in the gate's opening stays in); the gate's opening stays
    in, to one particle radius beyond the table's edge, marked ``GATE_STRIP`` (128) instead
    of 255 beyond the inset edge."""
    if not isinstance(calibration, CameraCalibration):
        calibration = CameraCalibration(np.asarray(calibration, float), np.eye(3))
    region = np.zeros(shape, np.uint8)
    m = REGION_INSET_M
    (x0, x1), (y0, y1) = workspace.table_x, workspace.table_y
    table = np.array([[x0 + m, y0 + m], [x1 - m, y0 + m], [x1 - m, y1 - m], [x0 + m, y1 - m]])
    cv2.fillPoly(region, [_polygon(calibration, table)], 255)
    # the gate's opening up to one particle radius beyond the edge: a straggler balanced on
    # the edge stays whole (what lies beyond the edge is dropped by its table position)
    r, w = workspace.particle_radius_m, workspace.gate_opening_m / 2
    gate = np.array([[x1 - m, -w], [x1 + r, -w], [x1 + r, w], [x1 - m, w]])
    strip = np.zeros(shape, np.uint8)
    cv2.fillPoly(strip, [_polygon(calibration, gate)], 255)
    region[(strip > 0) & (region == 0)] = GATE_STRIP
    half = workspace.wall_thickness_m / 2 + m
    for a, b in workspace.walls:
        along = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
        side = np.array([-along[1], along[0]]) * half
        a, b = a - along * m, b + along * m
        cv2.fillPoly(
            region, [_polygon(calibration, np.array([a + side, b + side, b - side, a - side]))], 0
        )
    return region


_T = np.linspace(0.0, 1.0, 17)[:-1, None]


def _polygon(calibration: CameraCalibration, corners: np.ndarray) -> np.ndarray:
    """int32 pixel polygon of a table-frame polygon (edges sampled: the lens bends them)."""
    ring = np.vstack(
        [p + _T * (q - p) for p, q in zip(corners, np.roll(corners, -1, 0), strict=True)]
    )
    return np.rint(calibration.to_image(ring)).astype(np.int32)
