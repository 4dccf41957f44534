"""The episode row as its readers see it: one frozen, typed value parsed once.

An episode row is the spec's ``report.json`` (and each ``eval`` episode): a JSON object written
by ``twin.episode.report_row`` and extended by the rollout (planner fields), the batch engine
(``params``) and ``sheepdog robot`` (``live``, ``stopped``, ``finished``). The aggregates
(``twin.batch.aggregate``), the sweep plots (``twin.batch.plots``), Table I (``twin.table1``)
and the CSV export (``twin.batch.export``) read rows only through :class:`ReportRow`, so the
fields they depend on are named once, here, with their types; the JSON written is untouched
(``ReportRow.fields`` is the row as written, read-only).

A field that is missing, null or of the wrong type (an old row, a failed measurement) reads
as None and is left out of the statistics, never a crash.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

Trace = tuple[float | None, ...]


def _num(v: Any) -> float | None:
    """A finite JSON number as a float (booleans are not numbers here), else None."""
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def _int(v: Any) -> int | None:
    return v if isinstance(v, int) and not isinstance(v, bool) else None


def _trace(v: Any) -> Trace:
    return tuple(_num(x) for x in v) if isinstance(v, list | tuple) else ()


@dataclass(frozen=True)
class CohesionFigures:
    """The row's ``cohesion`` object (spec: ``initial``, ``final``, ``mean``, ``min``,
    ``peak``; the herding-phase term means ``density_mean``, ``regularity_mean``), each
    dimensionless in [0, 1] or None."""

    initial: float | None = None
    final: float | None = None
    mean: float | None = None
    min: float | None = None
    peak: float | None = None
    density_mean: float | None = None
    regularity_mean: float | None = None

    @classmethod
    def of(cls, value: Any) -> CohesionFigures:
        """Parse a row's ``cohesion`` value (anything but an object gives all None)."""
        m = value if isinstance(value, Mapping) else {}
        return cls(
            initial=_num(m.get("initial")),
            final=_num(m.get("final")),
            mean=_num(m.get("mean")),
            min=_num(m.get("min")),
            peak=_num(m.get("peak")),
            density_mean=_num(m.get("density_mean")),
            regularity_mean=_num(m.get("regularity_mean")),
        )


@dataclass(frozen=True)
class ReportRow:
    """One episode row, typed.

    Attributes:
        strategy: the herding strategy's name (``"None"`` when absent).
        mode: the twin's mode (``arms`` | ``kinematic``; the row's own field, else its
            sweep parameter; None when neither says).
        seed: the scenario seed.
        params: the batch job's parameter set for this episode (empty outside a sweep).
        success: every particle ended in the box.
        particles_total, particles_in_box: counts.
        actions: decisions executed.
        sim_time_s, wall_time_s: simulated and wall-clock seconds.
        clusters_max: most particle groups seen at once.
        cohesion: the ``cohesion`` object.
        cohesion_trace, density_trace, regularity_trace: one value (or None) per observation.
        fields: the row as written (read-only), for exports that copy it.
    """

    strategy: str
    mode: str | None = None
    seed: int | None = None
    params: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    success: bool = False
    particles_total: int | None = None
    particles_in_box: int | None = None
    actions: int | None = None
    sim_time_s: float | None = None
    wall_time_s: float | None = None
    clusters_max: int | None = None
    cohesion: CohesionFigures = CohesionFigures()
    cohesion_trace: Trace = ()
    density_trace: Trace = ()
    regularity_trace: Trace = ()
    fields: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    @classmethod
    def of(cls, row: Mapping[str, Any] | ReportRow) -> ReportRow:
        """Parse a row (a ``ReportRow`` is returned as it is).

        Raises:
            TypeError: ``row`` is not a mapping.
        """
        if isinstance(row, ReportRow):
            return row
        if not isinstance(row, Mapping):
            raise TypeError(f"an episode row must be a JSON object, got {type(row).__name__}")
        params = row.get("params")
        params = dict(params) if isinstance(params, Mapping) else {}
        mode = row.get("mode") or params.get("mode")
        return cls(
            strategy=str(row.get("strategy")),
            mode=None if mode is None else str(mode),
            seed=_int(row.get("seed")),
            params=MappingProxyType(params),
            success=bool(row.get("success")),
            particles_total=_int(row.get("particles_total")),
            particles_in_box=_int(row.get("particles_in_box")),
            actions=_int(row.get("actions")),
            sim_time_s=_num(row.get("sim_time_s")),
            wall_time_s=_num(row.get("wall_time_s")),
            clusters_max=_int(row.get("clusters_max")),
            cohesion=CohesionFigures.of(row.get("cohesion")),
            cohesion_trace=_trace(row.get("cohesion_trace")),
            density_trace=_trace(row.get("density_trace")),
            regularity_trace=_trace(row.get("regularity_trace")),
            fields=MappingProxyType(dict(row)),
        )

    @property
    def delivered_fraction(self) -> float | None:
        """Particles in the box over particles in the scenario (None without a total)."""
        if not self.particles_total or self.particles_in_box is None:
            return None
        return self.particles_in_box / self.particles_total

    def param(self, key: str) -> Any:
        """The value of parameter ``key`` in this episode's set (None when not swept)."""
        return self.params.get(key)


__all__ = ["CohesionFigures", "ReportRow", "Trace"]
