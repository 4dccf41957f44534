"""Typed, key-naming access to a parsed TOML document, and the value checks of ``config``."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from clients.errors import ConfigError
from planner.workspace import Workspace

_MISSING = object()


class Reader:
    """Reads values from one TOML table, remembering which keys were used.

    Every failure raises :class:`ConfigError` naming the dotted key.
    """

    def __init__(self, data: Any, prefix: str) -> None:
        if not isinstance(data, dict):
            raise ConfigError(prefix or "<root>", f"must be a table, got {type(data).__name__}")
        self._data = data
        self._prefix = prefix
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        """The dotted name of ``name`` in this table."""
        return f"{self._prefix}.{name}" if self._prefix else name

    def keys(self) -> list[str]:
        """The keys present in this table."""
        return list(self._data)

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        """The value as parsed; ``default`` when absent, else an error."""
        self._used.add(name)
        if name not in self._data:
            if default is _MISSING:
                raise ConfigError(self.key(name), "is required but missing")
            return default
        return self._data[name]

    def table(self, name: str, optional: bool = False) -> Reader:
        """A reader for a sub-table (an empty one when ``optional`` and absent)."""
        value = self.raw(name, default={} if optional else _MISSING)
        return Reader(value, self.key(name))

    def string(self, name: str, default: Any = _MISSING) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise ConfigError(self.key(name), f"must be a string, got {value!r}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise ConfigError(self.key(name), f"must be true or false, got {value!r}")
        return value

    def choice(self, name: str, options: tuple[str, ...], default: Any = _MISSING) -> str:
        value = self.raw(name, default)
        if value not in options:
            raise ConfigError(self.key(name), f"must be one of {list(options)}, got {value!r}")
        return str(value)

    def number(
        self, name: str, lo: float, hi: float, default: Any = _MISSING, hint: str = ""
    ) -> float:
        """A finite number in [lo, hi]."""
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(self.key(name), f"must be a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v) or not lo <= v <= hi:
            where = f" ({hint})" if hint else ""
            raise ConfigError(self.key(name), f"must be within [{lo}, {hi}]{where}, got {value!r}")
        return v

    def vector(self, name: str, n: int) -> tuple[float, ...]:
        """A list of exactly ``n`` finite numbers."""
        value = self.raw(name)
        ok = isinstance(value, list) and len(value) == n
        ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
        if not ok or not all(math.isfinite(float(x)) for x in value):
            raise ConfigError(
                self.key(name), f"must be a list of {n} finite numbers, got {value!r}"
            )
        return tuple(float(x) for x in value)

    def all_items(self) -> dict[str, Any]:
        """Every key of this table (all marked used)."""
        self._used.update(self._data)
        return dict(self._data)

    def done(self) -> None:
        """Raise on the first key of this table that nothing read (a typo or unknown key)."""
        for name in self._data:
            if name not in self._used:
                raise ConfigError(self.key(name), "is not a known key")


def rigid_matrix(value: Any, key: str) -> np.ndarray:
    """A 4x4 rigid transform: orthonormal rotation with det +1, last row [0, 0, 0, 1]."""
    try:
        T = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(key, f"must be a 4x4 matrix of numbers, got {value!r}") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(key, f"must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or abs(np.linalg.det(R) - 1) > 1e-4:
        raise ConfigError(key, "rotation block must be orthonormal with determinant +1")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-9):
        raise ConfigError(key, f"last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    return T


def band(r: Reader, name: str) -> tuple[float, float]:
    """An interval ``[min, max]`` with min < max."""
    lo, hi = r.vector(name, 2)
    if not lo < hi:
        raise ConfigError(r.key(name), f"must be [min, max] with min < max, got {[lo, hi]}")
    return lo, hi


def workspace_table(r: Reader) -> Workspace:
    """The ``[workspace]`` table over ``planner.workspace.Workspace``'s defaults."""
    kinds = {f.name: f for f in dataclasses.fields(Workspace)}
    values: dict[str, Any] = {}
    for name in r.keys():  # noqa: SIM118 (Reader is not a dict)
        if name not in kinds:
            raise ConfigError(r.key(name), f"is not a known key; valid: {sorted(kinds)}")
        default = getattr(Workspace(), name)
        if name == "extra_walls":
            walls = r.raw(name)
            try:
                arr = np.array(walls, dtype=float)
            except (TypeError, ValueError):
                arr = np.zeros(0)
            if arr.ndim != 3 or arr.shape[1:] != (2, 2) or not np.all(np.isfinite(arr)):
                raise ConfigError(
                    r.key(name), f"must be a list of [[x1, y1], [x2, y2]], got {walls!r}"
                )
            values[name] = tuple(tuple(tuple(p) for p in w) for w in arr.tolist())
        elif isinstance(default, tuple):
            values[name] = r.vector(name, 2)
        else:
            values[name] = r.number(name, 1e-6, 10.0)
    r.done()
    try:
        return Workspace(**values)
    except ValueError as exc:
        first = str(exc).split(" ", 1)[0]  # Workspace's messages start with the field name
        raise ConfigError(r.key(first) if first in kinds else "workspace", str(exc)) from None


def homography_matrix(value: Any, key: str) -> np.ndarray:
    """A finite, invertible 3x3 matrix (pixels -> table plane)."""
    try:
        H = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(key, f"must be a 3x3 matrix of numbers, got {value!r}") from None
    if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-15:
        raise ConfigError(key, "must be a finite, invertible 3x3 matrix")
    return H
