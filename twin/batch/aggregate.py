"""Aggregates of episode rows per strategy and parameter set: mean, std and 95 % intervals.

Means of continuous metrics get a Student-t interval (``mean +- t(0.975, n-1) s / sqrt(n)``);
the success rate, a proportion, gets the Wilson score interval (Wilson 1927), which stays
inside [0, 1] and is sensible at 0 % or 100 %. No SciPy: the t quantiles for 1..30 degrees of
freedom are the standard table values and beyond that the Cornish-Fisher expansion
(Abramowitz & Stegun 26.7.5), which is within 1e-3 of the table from 30 on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from twin.report_row import ReportRow

_Z975 = 1.959963984540054
_T975 = (
    12.706,
    4.303,
    3.182,
    2.776,
    2.571,
    2.447,
    2.365,
    2.306,
    2.262,
    2.228,
    2.201,
    2.179,
    2.160,
    2.145,
    2.131,
    2.120,
    2.110,
    2.101,
    2.093,
    2.086,
    2.080,
    2.074,
    2.069,
    2.064,
    2.060,
    2.056,
    2.052,
    2.048,
    2.045,
    2.042,
)


def t_quantile_975(df: int) -> float:
    """Two-sided 95 % Student-t critical value ``t(0.975, df)`` for ``df >= 1``."""
    if df < 1:
        raise ValueError(f"degrees of freedom must be >= 1, got {df}")
    if df <= len(_T975):
        return _T975[df - 1]
    z = _Z975
    return (
        z
        + (z**3 + z) / (4 * df)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3)
    )


def summarize(values: Iterable[float]) -> dict[str, Any]:
    """``{"n", "mean", "std", "ci95": [lo, hi]}`` (sample std, ddof=1; None when undefined)."""
    xs = [float(v) for v in values]
    n = len(xs)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "ci95": None}
    mean = math.fsum(xs) / n
    if n == 1:
        return {"n": 1, "mean": mean, "std": 0.0, "ci95": None}
    std = math.sqrt(math.fsum((x - mean) ** 2 for x in xs) / (n - 1))
    half = t_quantile_975(n - 1) * std / math.sqrt(n)
    return {"n": n, "mean": mean, "std": std, "ci95": [mean - half, mean + half]}


def wilson_interval(k: int, n: int, z: float = _Z975) -> tuple[float, float]:
    """Wilson score interval of ``k`` successes in ``n`` trials (``0 <= k <= n``, ``n >= 1``).

    Written in counts, ``(k + z^2/2 +- z sqrt(k (n-k) / n + z^2/4)) / (n + z^2)``, so the
    bounds are exact where the closed form is: 0 at ``k = 0`` and 1 at ``k = n`` (the float
    evaluation of the proportion form ends at 0.9999999999999999 there). The result always
    contains the estimate: ``0 <= lo <= k/n <= hi <= 1``.
    """
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    z2 = z * z
    centre = k + z2 / 2
    half = z * math.sqrt(k * (n - k) / n + z2 / 4)
    lo = 0.0 if k == 0 else (centre - half) / (n + z2)
    hi = 1.0 if k == n else (centre + half) / (n + z2)
    p = k / n
    # 0 < k < n leaves a margin of order z sqrt(p(1-p)/n) >> rounding; the clamps only
    # guard the float evaluation, they never move a bound by more than an ulp or two.
    return max(0.0, min(lo, p)), min(1.0, max(hi, p))


def summarize_proportion(successes: Iterable[bool]) -> dict[str, Any]:
    """Like :func:`summarize` for 0/1 outcomes, with the Wilson score interval."""
    flags = [bool(s) for s in successes]
    out = summarize(1.0 if s else 0.0 for s in flags)
    if out["n"] == 0:
        return out
    out["ci95"] = list(wilson_interval(sum(flags), out["n"]))
    return out


METRICS: dict[str, Callable[[ReportRow], float | None]] = {
    "particles_in_box": lambda r: _f(r.particles_in_box),
    "particles_total": lambda r: _f(r.particles_total),
    "delivered_fraction": lambda r: r.delivered_fraction,
    "actions": lambda r: _f(r.actions),
    "sim_time_s": lambda r: r.sim_time_s,
    "wall_time_s": lambda r: r.wall_time_s,
    "density": lambda r: r.cohesion.density_mean,
    "regularity": lambda r: r.cohesion.regularity_mean,
    "cohesiveness": lambda r: r.cohesion.mean,
    "cohesion_initial": lambda r: r.cohesion.initial,
    "cohesion_final": lambda r: r.cohesion.final,
    "cohesion_min": lambda r: r.cohesion.min,
    "cohesion_peak": lambda r: r.cohesion.peak,
    "clusters_max": lambda r: _f(r.clusters_max),
}
"""Metric name -> its value in an episode row (``twin.report_row.ReportRow``), None when the
row has none."""


def _f(v: int | None) -> float | None:
    return None if v is None else float(v)


def group_label(strategy: str, params: Mapping[str, Any], single_set: bool) -> str:
    """Aggregate key: the strategy name, plus ``[k=v,...]`` when the job sweeps parameters."""
    if single_set or not params:
        return strategy
    return f"{strategy}[{','.join(f'{k}={v}' for k, v in params.items())}]"


def aggregate(
    episodes: Sequence[Mapping[str, Any] | ReportRow],
    failures: Sequence[Mapping[str, Any]] = (),
    single_set: bool = True,
) -> dict[str, dict[str, Any]]:
    """Aggregates per strategy (and parameter set).

    Args:
        episodes: finished rows (each with ``strategy`` and ``params``), read as
            :class:`~twin.report_row.ReportRow`.
        failures: failed tasks (each with ``strategy`` and ``params``), counted per group.
        single_set: the job has one parameter set, so groups are keyed by strategy only.

    Returns:
        ``{label: {"strategy", "params", "episodes", "failed", "success_rate": stats,
        metric: stats, ...}}`` with ``stats`` from :func:`summarize`, in first-seen order.
    """
    groups: dict[str, list[ReportRow]] = {}
    meta: dict[str, dict[str, Any]] = {}

    def group(strategy: Any, params: dict[str, Any]) -> str:
        label = group_label(str(strategy), params, single_set)
        meta.setdefault(label, {"strategy": strategy, "params": params, "failed": 0})
        groups.setdefault(label, [])
        return label

    rows = [ReportRow.of(e) for e in episodes]
    for row in rows:
        groups[group(row.strategy, dict(row.params))].append(row)
    for f in failures:  # failed tasks: not rows, just their strategy and parameter set
        meta[group(f.get("strategy"), dict(f.get("params") or {}))]["failed"] += 1
    out: dict[str, dict[str, Any]] = {}
    for label, mine in groups.items():
        agg: dict[str, Any] = dict(meta[label], episodes=len(mine))
        agg["success_rate"] = summarize_proportion(r.success for r in mine)
        for name, fn in METRICS.items():
            agg[name] = summarize(v for v in (fn(r) for r in mine) if v is not None)
        out[label] = agg
    return out
