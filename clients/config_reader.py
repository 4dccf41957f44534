"""Typed, key-naming access to one table of a parsed TOML document (used by ``config``)."""

from __future__ import annotations

import math
from typing import Any

from clients.errors import ConfigError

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
