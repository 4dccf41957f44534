"""Plots of cohesion and success rate against each swept parameter (matplotlib, Agg canvas).

One PNG per parameter with more than one value in the job's grid: left, the mean herding-phase
cohesiveness (``cohesion.mean``) with its 95 % t interval; right, the success rate with its
Wilson interval; one line per strategy. Episodes are pooled over the other parameters.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from twin.batch.aggregate import METRICS, summarize, summarize_proportion
from twin.report_row import ReportRow

Rows = Sequence[Mapping[str, Any] | ReportRow]


def swept_parameters(episodes: Rows) -> dict[str, list[Any]]:
    """Parameters taking more than one value over the episodes, values in first-seen order."""
    seen: dict[str, dict[str, Any]] = {}
    for e in map(ReportRow.of, episodes):
        for k, v in e.params.items():
            seen.setdefault(k, {})[json.dumps(v)] = v
    return {k: list(vs.values()) for k, vs in seen.items() if len(vs) > 1}


def sweep_series(episodes: Rows, key: str) -> dict[str, list[tuple[Any, dict, dict]]]:
    """``{strategy: [(value, cohesion stats, success stats), ...]}`` for parameter ``key``."""
    rows = [ReportRow.of(e) for e in episodes]
    values = swept_parameters(rows).get(key, [])
    out: dict[str, list[tuple[Any, dict, dict]]] = {}
    for strategy in dict.fromkeys(r.strategy for r in rows):
        series = []
        for v in values:
            mine = [r for r in rows if r.strategy == strategy and r.param(key) == v]
            coh = [c for c in (METRICS["cohesiveness"](r) for r in mine) if c is not None]
            series.append((v, summarize(coh), summarize_proportion(r.success for r in mine)))
        out[strategy] = series
    return out


def _error_bars(
    means: Sequence[float], intervals: Sequence[Sequence[float] | None]
) -> tuple[list[float], list[float]]:
    """Lower and upper bar lengths (>= 0) of intervals around their means (None: no bar).

    An interval that misses its mean by rounding gives a zero-length bar on that side
    rather than the negative length matplotlib refuses.
    """
    lo, hi = [], []
    for m, ci in zip(means, intervals, strict=True):
        a, b = ci if ci is not None else (m, m)
        lo.append(max(0.0, m - a))
        hi.append(max(0.0, b - m))
    return lo, hi


def plot_sweeps(episodes: Rows, out_dir: str | Path, stem: str = "sweep") -> list[Path]:
    """Write ``{stem}_{param}.png`` for every swept parameter; returns the paths written."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    episodes = [ReportRow.of(e) for e in episodes]
    for key, values in swept_parameters(episodes).items():
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        fig = Figure(figsize=(9, 3.6), dpi=100)
        FigureCanvasAgg(fig)
        ax_c, ax_s = fig.subplots(1, 2)
        for strategy, series in sweep_series(episodes, key).items():
            xs = [v if numeric else i for i, (v, _, _) in enumerate(series)]
            for ax, idx in ((ax_c, 1), (ax_s, 2)):
                pts = [
                    (x, s[idx])
                    for x, s in zip(xs, series, strict=True)
                    if s[idx]["mean"] is not None
                ]
                if not pts:
                    continue
                px = [p[0] for p in pts]
                py = [p[1]["mean"] for p in pts]
                lo, hi = _error_bars(py, [st["ci95"] for _, st in pts])
                ax.errorbar(px, py, yerr=[lo, hi], marker="o", capsize=3, label=strategy)
        for ax, title in ((ax_c, "cohesiveness (herding phase)"), (ax_s, "success rate")):
            ax.set_xlabel(key)
            ax.set_title(title)
            ax.set_ylim(0, 1.05)
            ax.grid(alpha=0.3)
            if not numeric:
                ax.set_xticks(range(len(values)), [str(v) for v in values])
        ax_s.legend(loc="best", fontsize="small")
        fig.tight_layout()
        safe = "".join(c if c.isalnum() or c in "_-" else "_" for c in key)
        path = out_dir / f"{stem}_{safe}.png"
        fig.savefig(path)
        written.append(path)
    return written
