"""The figures of Table I's run: the paper's Fig. 6 (cohesion over the episode) and the sweep.

Matplotlib is imported only when a figure is drawn (Agg canvas, no display needed).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.batch.aggregate import METRICS, summarize, summarize_proportion
from twin.report_row import ReportRow
from twin.table1 import SWEEPS, Row, column


def _trace(values: Sequence[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in values], dtype=float)


TRACES: tuple[tuple[Callable[[ReportRow], Sequence[float | None]], str], ...] = (
    (lambda r: r.density_trace, "density"),
    (lambda r: r.regularity_trace, "regularity"),
    (lambda r: r.cohesion_trace, "cohesiveness"),
)
"""(a row's trace, its title) of Fig. 6's panels."""


def mean_traces(
    rows: Sequence[Row], trace: Callable[[ReportRow], Sequence[float | None]], points: int = 21
) -> np.ndarray:
    """The rows' ``trace`` resampled to ``points`` steps of episode progress [0, 1] and
    averaged over episodes (NaN where no episode has a value); (points,)."""
    grid = np.linspace(0.0, 1.0, points)
    stack = []
    for r in map(ReportRow.of, rows):
        t = _trace(trace(r))
        ok = np.isfinite(t)
        if ok.sum() < 1:
            continue
        x = np.linspace(0.0, 1.0, t.size) if t.size > 1 else np.zeros(1)
        stack.append(np.interp(grid, x[ok], t[ok]) if ok.sum() > 1 else np.full(points, t[ok][0]))
    if not stack:
        return np.full(points, np.nan)
    return np.nanmean(np.vstack(stack), axis=0)


def _figure(ncols: int, nrows: int = 1, size: tuple[float, float] = (12, 3.6)) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    return fig, np.atleast_2d(fig.subplots(nrows, ncols, squeeze=False))


def evolution_figure(rows: Sequence[Row], path: Path, averaged: bool) -> Path:
    """The paper's Fig. 6: density, regularity and cohesiveness over the episode, one line
    per strategy and mode; for the lowest seed (x: observation) or averaged over seeds (x:
    progress)."""
    fig, axes = _figure(3)
    typed = [ReportRow.of(r) for r in rows]
    for name in dict.fromkeys(column(r) for r in typed):
        mine = [r for r in typed if column(r) == name]
        for ax, (trace, title) in zip(axes[0], TRACES, strict=True):
            if averaged:
                y = mean_traces(mine, trace)
                ax.plot(np.linspace(0, 1, y.size), y, marker=".", label=f"{name} ({len(mine)})")
            else:
                first = min(mine, key=lambda r: r.seed or 0)
                ax.plot(_trace(trace(first)), marker=".", label=f"{name} seed {first.seed}")
            ax.set_title(title)
            ax.set_ylim(0, 1.05)
            ax.set_xlabel("episode progress" if averaged else "observation")
    axes[0][0].legend(fontsize=7)
    how = "mean over seeds" if averaged else "one seed per strategy"
    fig.suptitle(f"Cohesion over the episode (paper's Fig. 6), {how}")
    fig.tight_layout()
    fig.savefig(path)
    return path


def sweep_figure(rows: Sequence[Row], path: Path) -> Path:
    """Success rate and cohesiveness of ``herd`` against harmonics N and farthest points k."""
    fig, axes = _figure(2, 2, (9, 6))
    typed = [ReportRow.of(r) for r in rows]
    for j, (key, values) in enumerate(SWEEPS.items()):
        succ, coh = [], []
        for v in values:
            mine = [r for r in typed if r.param(key) == v]  # None: a row of the other sweep
            succ.append(summarize_proportion(r.success for r in mine))
            coh.append(summarize(c for c in map(METRICS["cohesiveness"], mine) if c is not None))
        for i, (series, label) in enumerate(((succ, "success rate"), (coh, "cohesiveness"))):
            ax = axes[i][j]
            xs = [v for v, s in zip(values, series, strict=True) if s["mean"] is not None]
            ys = [s["mean"] for s in series if s["mean"] is not None]
            pairs = list(zip(ys, _nn(series), strict=True))
            err = np.maximum(0.0, [[m - (s["ci95"] or [m, m])[0] for m, s in pairs],
                                   [(s["ci95"] or [m, m])[1] - m for m, s in pairs]])  # fmt: skip
            if xs:
                ax.errorbar(xs, ys, yerr=err, marker="o", capsize=3)
            ax.set_xlabel(key)
            ax.set_ylabel(label)
            ax.set_ylim(0, 1.05)
    fig.suptitle("herd: sweep of harmonics N (k = 5) and farthest points k (N = 5), 95 % intervals")
    fig.tight_layout()
    fig.savefig(path)
    return path


def _nn(series: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [s for s in series if s["mean"] is not None]
