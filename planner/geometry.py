"""Small plane-geometry helpers shared by the planner (metres or pixels, any 2-D frame)."""

from __future__ import annotations

import numpy as np

from planner.errors import DegenerateContour, InvalidInput


def as_points(points: object, name: str = "points", min_points: int = 1) -> np.ndarray:
    """Validate and copy an (n, 2) array of finite floats.

    Raises:
        InvalidInput: wrong shape, non-numeric, NaN/inf, or fewer than ``min_points`` rows.
    """
    try:
        arr = np.array(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"{name} must be numeric (n, 2) coordinates: {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidInput(f"{name} must have shape (n, 2), got {arr.shape}")
    if arr.shape[0] < min_points:
        raise InvalidInput(f"{name} needs at least {min_points} points, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} holds NaN or inf")
    return arr


def signed_area(polygon: np.ndarray) -> float:
    """Shoelace area of a closed polygon (n, 2), first point not repeated; > 0 when CCW."""
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def polygon_centroid(polygon: np.ndarray) -> np.ndarray:
    """Area centroid (2,) of a simple polygon (n, 2).

    Raises:
        DegenerateContour: fewer than 3 points or zero area.
    """
    if polygon.shape[0] < 3:
        raise DegenerateContour(f"a polygon needs at least 3 points, got {polygon.shape[0]}")
    a = signed_area(polygon)
    if abs(a) < 1e-18:
        raise DegenerateContour("polygon has zero area")
    x, y = polygon[:, 0], polygon[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    return np.array([np.sum((x + xn) * cross), np.sum((y + yn) * cross)]) / (6.0 * a)


def ensure_ccw(polygon: np.ndarray) -> np.ndarray:
    """Return the polygon in counter-clockwise order (a new array)."""
    return polygon.copy() if signed_area(polygon) >= 0 else polygon[::-1].copy()


def point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance from each of ``points`` (n, 2) to the segment a-b (2,), shape (n,)."""
    ab = b - a
    denom = float(np.dot(ab, ab))
    if denom == 0.0:
        return np.linalg.norm(points - a, axis=1)
    t = np.clip((points - a) @ ab / denom, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)
