"""Validation of the refiner's inputs (checked once at the boundary; the core trusts them)."""

from __future__ import annotations

import math

import numpy as np

from planner.errors import InvalidInput

REFERENCES = ("segment", "path")


def check_walls(walls: object, max_walls: int) -> np.ndarray:
    """Validate wall segments: (k, 2, 2) finite, k <= max_walls, each of positive length.

    Raises:
        InvalidInput: on a bad shape, NaN/inf, too many walls or a zero-length wall.
    """
    try:
        arr = np.array(walls, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"walls must be numeric (k, 2, 2) segments: {exc}") from None
    if arr.size == 0:
        return np.zeros((0, 2, 2))
    if arr.ndim != 3 or arr.shape[1:] != (2, 2):
        raise InvalidInput(f"walls must have shape (k, 2, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput("walls hold NaN or inf")
    if arr.shape[0] > max_walls:
        raise InvalidInput(f"at most {max_walls} walls (MPCSettings.max_walls), got {arr.shape[0]}")
    lengths = np.linalg.norm(arr[:, 1] - arr[:, 0], axis=1)
    if np.any(lengths < 1e-6):
        raise InvalidInput(f"every wall needs a length >= 1e-6 m, got lengths {lengths.tolist()}")
    return arr


def check_start(start: object) -> np.ndarray:
    """Validate a start pose [x, y, theta] (3 finite numbers).

    Raises:
        InvalidInput: wrong size, non-numeric, NaN or inf.
    """
    try:
        arr = np.array(start, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"start must be [x, y, theta]: {exc}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InvalidInput(f"start must be 3 finite numbers [x, y, theta], got {start!r}")
    return arr


def check_clearance(clearance_m: object, default: float) -> float:
    """The clearance (m): ``default`` when None, else a finite number >= 0.

    Raises:
        InvalidInput: not a number, NaN/inf or negative.
    """
    try:
        c = float(default if clearance_m is None else clearance_m)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidInput(f"clearance_m must be a number, got {clearance_m!r}") from None
    if not (math.isfinite(c) and c >= 0):
        raise InvalidInput(f"clearance_m must be a finite number >= 0, got {c!r}")
    return c


def check_reference(reference: object) -> str:
    """The reference mode, one of ``REFERENCES``.

    Raises:
        InvalidInput: any other value.
    """
    if reference not in REFERENCES:
        raise InvalidInput(f"reference must be one of {REFERENCES}, got {reference!r}")
    return str(reference)


def check_u_prev(u_prev: object) -> np.ndarray:
    """The input before the horizon [v, omega] (2 finite numbers).

    Raises:
        InvalidInput: wrong size, non-numeric, NaN or inf.
    """
    try:
        up = np.array(u_prev, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInput(f"u_prev must be 2 finite numbers [v, omega], got {u_prev!r}") from None
    if up.shape != (2,) or not np.all(np.isfinite(up)):
        raise InvalidInput(f"u_prev must be 2 finite numbers [v, omega], got {u_prev!r}")
    return up
