"""Calibration helpers for the cell: camera homography from ArUco markers, table->base fit.

* :func:`homography_from_markers`: detect ArUco markers with OpenCV's ``ArucoDetector`` (the
  only API in OpenCV 5) and fit ``H_table_pixel`` (pixels -> table plane) from the marker
  centres, whose table-frame positions are known (measured or printed on a calibration
  sheet), via ``planner.calibration.fit_homography``.
* :func:`fit_rigid_transform`: the rigid transform ``T_base_table`` from points touched with
  the TCP: their table-frame coordinates and the TCP positions the arm reports (base frame).
  Least squares in closed form (Kabsch 1976; Umeyama 1991 without scale), with the
  reflection correction, so ``R`` is a proper rotation.

Run ``python -m clients.calibration --help`` to print config snippets from CSV files.
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from clients.errors import CalibrationError
from planner.errors import InvalidImage
from planner.image_decode import decode_image


@dataclass(frozen=True)
class MarkerFit:
    """A fitted homography and how well it explains the markers.

    Attributes:
        H_table_pixel: (3, 3) pixels -> table plane (metres).
        ids: marker ids used, in order.
        pixel_centres: (n, 2) detected centres, pixels.
        rms_m: RMS distance between mapped centres and their table positions, metres.
    """

    H_table_pixel: np.ndarray
    ids: tuple[int, ...]
    pixel_centres: np.ndarray
    rms_m: float


def detect_markers(
    image_rgb: np.ndarray, dictionary: int = cv2.aruco.DICT_4X4_50
) -> dict[int, np.ndarray]:
    """ArUco markers in an RGB (or grey) image: ``{id: (4, 2) corners in pixels}``."""
    img = np.asarray(image_rgb)
    if img.dtype != np.uint8 or img.ndim not in (2, 3):
        raise CalibrationError(
            f"image must be a uint8 grey or RGB array, got {img.dtype} {img.shape}"
        )
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(dictionary), cv2.aruco.DetectorParameters()
    )
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None:
        return {}
    return {
        int(i): c.reshape(4, 2).astype(float) for i, c in zip(ids.ravel(), corners, strict=True)
    }


def homography_from_markers(
    image_rgb: np.ndarray,
    marker_table_xy: dict[int, tuple[float, float]],
    dictionary: int = cv2.aruco.DICT_4X4_50,
) -> MarkerFit:
    """Fit ``H_table_pixel`` from the centres of at least 4 known markers seen in the image.

    Args:
        image_rgb: top-down image, uint8.
        marker_table_xy: ``{marker id: (x, y)}`` of each marker centre, table frame, metres.
        dictionary: the ArUco dictionary the markers come from.

    Raises:
        CalibrationError: fewer than 4 known markers detected, or a degenerate layout.
    """
    from planner.calibration import fit_homography, pixels_to_table
    from planner.errors import PlannerError

    found = detect_markers(image_rgb, dictionary)
    ids = tuple(sorted(i for i in found if i in marker_table_xy))
    if len(ids) < 4:
        raise CalibrationError(
            f"need at least 4 known markers in view, found {list(ids)} of {sorted(marker_table_xy)}"
            f" (detected ids: {sorted(found)})"
        )
    px = np.array([found[i].mean(axis=0) for i in ids])
    tb = np.array([marker_table_xy[i] for i in ids], dtype=float)
    try:
        H = fit_homography(px, tb)
    except PlannerError as exc:
        raise CalibrationError(f"marker layout is degenerate: {exc}") from None
    rms = float(np.sqrt(np.mean(np.sum((pixels_to_table(H, px) - tb) ** 2, axis=1))))
    return MarkerFit(H, ids, px, rms)


def fit_rigid_transform(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares rigid transform T (4, 4) with ``dst ~ R @ src + t``.

    For ``T_base_table``: ``src`` = touched points in the table frame, ``dst`` = the TCP
    positions the arm reported there (``getActualTCPPose()[:3]``, base frame).

    Args:
        src, dst: (n, 3) corresponding points, n >= 3, not all on one line.

    Returns:
        (T, rms residual in the units of the points).

    Raises:
        CalibrationError: shapes differ, fewer than 3 points, NaN/inf or collinear points.
    """
    a, b = np.asarray(src, dtype=float), np.asarray(dst, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape:
        raise CalibrationError(f"points must be two (n, 3) arrays, got {a.shape} and {b.shape}")
    if a.shape[0] < 3:
        raise CalibrationError(f"need at least 3 touched points, got {a.shape[0]}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise CalibrationError("points hold NaN or inf")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    A, B = a - ca, b - cb
    sv = np.linalg.svd(A, compute_uv=False)
    if sv[0] < 1e-9 or sv[1] < 1e-6 * sv[0]:
        raise CalibrationError("touched points are collinear or coincident: spread them out")
    U, _, Vt = np.linalg.svd(A.T @ B)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    t = cb - R @ ca
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    rms = float(np.sqrt(np.mean(np.sum((a @ R.T + t - b) ** 2, axis=1))))
    return T, rms


def _matrix_toml(name: str, M: np.ndarray) -> str:
    rows = ",\n".join("  [" + ", ".join(f"{v:.6f}" for v in row) + "]" for row in M)
    return f"{name} = [\n{rows},\n]"


def _read_csv(path: Path, columns: int) -> np.ndarray:
    """Numeric rows of a CSV file; a first row that is not numeric is taken as a header."""
    try:
        with path.open(newline="") as f:
            rows = [r for r in csv.reader(f) if r and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise CalibrationError(f"cannot read {path}: {exc.strerror}") from None
    data = []
    for i, r in enumerate(rows):
        try:
            data.append([float(x) for x in r])
        except ValueError as exc:
            if i == 0:
                continue  # header
            raise CalibrationError(f"{path} row {i + 1}: {exc}") from None
    arr = np.array(data, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != columns:
        raise CalibrationError(f"{path}: expected rows of {columns} numbers")
    return arr


def main(argv: list[str] | None = None) -> int:
    """``python -m clients.calibration {rigid,homography} ...``: print config snippets."""
    p = argparse.ArgumentParser(prog="python -m clients.calibration")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("rigid", help="T_base_table from touched points")
    r.add_argument("points", type=Path, help="CSV: x_table,y_table,z_table,x_base,y_base,z_base")
    h = sub.add_parser("homography", help="H_table_pixel from ArUco markers")
    h.add_argument("image", type=Path)
    h.add_argument("markers", type=Path, help="CSV: id,x_table,y_table (marker centres)")
    args = p.parse_args(argv)
    try:
        if args.cmd == "rigid":
            pts = _read_csv(args.points, 6)
            T, rms = fit_rigid_transform(pts[:, :3], pts[:, 3:])
            print(_matrix_toml("T_base_table", T))
            print(f"# rms residual {rms * 1000:.2f} mm over {len(pts)} points")
        else:
            try:
                rgb = decode_image(args.image.read_bytes())
            except (OSError, InvalidImage) as exc:
                raise CalibrationError(f"cannot read image {args.image}: {exc}") from None
            m = _read_csv(args.markers, 3)
            fit = homography_from_markers(rgb, {int(i): (x, y) for i, x, y in m})
            print(_matrix_toml("H_table_pixel", fit.H_table_pixel))
            print(f"# rms residual {fit.rms_m * 1000:.2f} mm over markers {list(fit.ids)}")
    except CalibrationError as exc:
        print(f"calibration: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
