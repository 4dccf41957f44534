"""The paper's Table I regenerated in the twin, with its outcomes, Fig. 6 and a parameter sweep.

Table I of the paper compares the cohesion (density, regularity, cohesiveness) of regular
shapes at density 0.5 with four real trials: Ours 0.846 / 0.811 / 68.5 %, MPC [Gold et al.
2022] 0.917 / 0.685 / 62.4 %, Landmark [Vardy] 0.698 / 0.828 / 57.8 %, Manual 0.866 / 0.809 /
70.1 %. Here the regular shapes are computed by the project's metric code (circles of radius
2, 4, 8 sampled at 256 points, regularity 1.000 to three decimals; squares 4x4, 8x8 and the
8x2 rectangle as the spec's 8-point polygons, corners and edge midpoints), and every
strategy is run over many seeds. A strategy's figure is the mean over episodes of the
herding-phase means (the spec's ``cohesion.mean``, ``cohesion.density_mean``,
``cohesion.regularity_mean``) with its 95 % Student-t interval. Manual aggregation is not
simulated: its column is the paper's figure.

``generate(rows, sweep_rows, out_dir)`` writes ``table1.md``, ``table1.csv``,
``outcomes.csv``, ``cohesion_evolution_seed.png``, ``cohesion_evolution_mean.png``,
``sweep.png`` and ``episodes.json`` (``twin.table1_figures`` draws the figures);
``run_rows`` produces the rows through the batch engine (``twin.batch``) or in-process for
tiny runs and tests.
"""

from __future__ import annotations

import csv
import hashlib
import importlib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner.cohesion import Cohesion, cohesion_from_polygon
from planner.geometry import signed_area
from twin.batch.aggregate import METRICS as BATCH_METRICS
from twin.batch.aggregate import summarize, summarize_proportion
from twin.report_row import ReportRow

STRATEGIES = ("herd", "direct", "mpc-direct", "landmark", "strombom")
PAPER = {  # Table I of the paper: (density, regularity, cohesiveness)
    "Ours": (0.846, 0.811, 0.685),
    "MPC": (0.917, 0.685, 0.624),
    "Landmark": (0.698, 0.828, 0.578),
    "Manual": (0.866, 0.809, 0.701),
}
PAPER_SHAPES = {
    "circle r=2": (0.5, 1.0, 0.5),
    "circle r=4": (0.5, 1.0, 0.5),
    "circle r=8": (0.5, 1.0, 0.5),
    "square 4x4": (0.5, 0.934, 0.467),
    "square 8x8": (0.5, 0.934, 0.467),
    "rectangle 8x2": (0.5, 0.682, 0.341),
}
PAPER_COLUMN = {"herd": "Ours", "mpc-direct": "MPC", "landmark": "Landmark"}
TERMS = ("density", "regularity", "cohesiveness")
SWEEPS = {"harmonics": (3, 5, 8, 12), "farthest_points": (3, 5, 7)}

Row = Mapping[str, Any] | ReportRow


DEVELOPMENT_SEEDS = (0, 50)
"""Seeds 0..49: everything was tuned on these (closed loop, physics, rules, perception)."""
TEST_SEEDS = (1000, 1050)
"""Seeds 1000..1049: held out, never tuned on; Table I and ``sheepdog table1`` report them."""


def rectangle_points(width: float, height: float) -> np.ndarray:
    """The spec's 8-point rectangle (8, 2): corners and edge midpoints, CCW, centred."""
    w, h = width / 2, height / 2
    return np.array([[-w, -h], [0, -h], [w, -h], [w, 0], [w, h], [0, h], [-w, h], [-w, 0]])


def circle_points(radius: float, samples: int = 64) -> np.ndarray:
    """``samples`` points (n, 2) evenly on a circle, CCW."""
    a = 2 * math.pi * np.arange(samples) / samples
    return radius * np.column_stack([np.cos(a), np.sin(a)])


def regular_shapes(density: float = 0.5, samples: int = 256) -> dict[str, Cohesion]:
    """Cohesion of the paper's regular shapes at the given density (metric code)."""
    shapes = {f"circle r={r}": circle_points(r, samples) for r in (2, 4, 8)}
    shapes.update({"square 4x4": rectangle_points(4, 4), "square 8x8": rectangle_points(8, 8)})
    shapes["rectangle 8x2"] = rectangle_points(8, 2)
    return {k: cohesion_from_polygon(p, density * abs(signed_area(p))) for k, p in shapes.items()}


METRICS: dict[str, Callable[[ReportRow], float | None]] = {
    name: BATCH_METRICS[name]
    for name in ("density", "regularity", "cohesiveness", "particles_in_box",
                 "delivered_fraction", "clusters_max", "actions", "sim_time_s", "wall_time_s")
}  # fmt: skip
"""Table I's metrics: the batch aggregates' extractors (one definition of each)."""


def column(row: Row | ReportRow) -> str:
    """The Table I column of an episode row: its strategy, followed by its mode in
    parentheses when that is not ``arms`` (the default), e.g. ``herd (kinematic)``."""
    r = ReportRow.of(row)
    return r.strategy if r.mode in (None, "arms") else f"{r.strategy} ({r.mode})"


def strategy_stats(rows: Sequence[Row]) -> dict[str, dict[str, Any]]:
    """``{column: {"episodes", "success": stats, metric: stats}}`` (aggregate's summaries),
    one column per strategy and mode (``column``)."""
    out: dict[str, dict[str, Any]] = {}
    typed = [ReportRow.of(r) for r in rows]
    for name in dict.fromkeys(column(r) for r in typed):
        mine = [r for r in typed if column(r) == name]
        s: dict[str, Any] = {"episodes": len(mine)}
        s["success"] = summarize_proportion(r.success for r in mine)
        for key, fn in METRICS.items():
            s[key] = summarize(v for v in map(fn, mine) if v is not None)
        out[name] = s
    return out


def fmt(stats: Mapping[str, Any] | None, decimals: int = 3, scale: float = 1.0) -> str:
    """``mean ± half-width of the 95 % interval`` (just the mean for n = 1; n/a for none)."""
    if not stats or stats.get("mean") is None:
        return "n/a"
    m = stats["mean"] * scale
    if not stats.get("ci95"):
        return f"{m:.{decimals}f}"
    half = (stats["ci95"][1] - stats["ci95"][0]) / 2 * scale
    return f"{m:.{decimals}f} ± {half:.{decimals}f}"


def _ordered(stats: Mapping[str, Any]) -> list[str]:
    known = [s for s in STRATEGIES if s in stats]
    return known + [s for s in stats if s not in known]


def table1_columns(
    shapes: Mapping[str, Cohesion], stats: Mapping[str, Mapping[str, Any]]
) -> list[tuple[str, str, list[dict[str, Any] | None]]]:
    """Columns of Table I: (title, source, [stats-like dict per term]) in the paper's order:
    the regular shapes, then each strategy next to the paper's figure it corresponds to,
    then the paper's manual aggregation."""
    cols: list[tuple[str, str, list[dict[str, Any] | None]]] = []
    for name, c in shapes.items():
        vals = (c.density, c.regularity, c.cohesiveness)
        cols.append((name, "metric code", [{"mean": v, "ci95": None, "n": 1} for v in vals]))
    for name in _ordered(stats):
        cols.append((name, "twin", [dict(stats[name].get(t) or {}) or None for t in TERMS]))
        if name in PAPER_COLUMN:
            paper = PAPER[PAPER_COLUMN[name]]
            cols.append((f"paper: {PAPER_COLUMN[name]}", "paper", _paper(paper)))
    cols.append(("paper: Manual", "paper", _paper(PAPER["Manual"])))
    return cols


def _paper(vals: Sequence[float]) -> list[dict[str, Any] | None]:
    return [{"mean": v, "ci95": None, "n": 1} for v in vals]


def table1_markdown(shapes: Mapping[str, Cohesion], stats: Mapping[str, Any]) -> str:
    """Table I in Markdown: rows density, regularity, cohesiveness (in %, as the paper)."""
    cols = table1_columns(shapes, stats)
    lines = ["| | " + " | ".join(t for t, _, _ in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    lines.append("| source | " + " | ".join(s for _, s, _ in cols) + " |")
    lines.append("| episodes | " + " | ".join(_episodes(t, stats) for t, _, _ in cols) + " |")
    for i, term in enumerate(TERMS):
        pct = term == "cohesiveness"
        cells = [fmt(c[i], 1 if pct else 3, 100.0 if pct else 1.0) for _, _, c in cols]
        lines.append(f"| {term}{' (%)' if pct else ''} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _episodes(title: str, stats: Mapping[str, Any]) -> str:
    return str(stats[title]["episodes"]) if title in stats else ""


def write_table1_csv(shapes: Mapping[str, Cohesion], stats: Mapping[str, Any], path: Path) -> Path:
    """Table I as CSV: one line per (column, term) with mean, 95 % interval, n and source."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["column", "source", "term", "mean", "ci95_lo", "ci95_hi", "n"])
        for title, source, cells in table1_columns(shapes, stats):
            for term, c in zip(TERMS, cells, strict=True):
                c = c or {}
                lo, hi = c.get("ci95") or (None, None)
                w.writerow([title, source, term, c.get("mean"), lo, hi, c.get("n")])
    return path


OUTCOMES = (  # (title, metric, decimals, scale)
    ("delivered", "particles_in_box", 1, 1.0),
    ("delivered (%)", "delivered_fraction", 1, 100.0),
    ("clusters (max)", "clusters_max", 2, 1.0),
    ("actions", "actions", 1, 1.0),
    ("sim time (s)", "sim_time_s", 1, 1.0),
    ("wall time (s)", "wall_time_s", 1, 1.0),
)


def outcomes_markdown(stats: Mapping[str, Mapping[str, Any]]) -> str:
    """Success rate (Wilson 95 % interval), delivered, clusters, actions and times per strategy
    (mean ± half-width of the 95 % t interval)."""
    head = ["strategy", "episodes", "success", *(t for t, *_ in OUTCOMES)]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for name in _ordered(stats):
        s = stats[name]
        sr = s["success"]
        if sr.get("mean") is None:
            success = "n/a"
        else:
            lo, hi = sr.get("ci95") or (sr["mean"], sr["mean"])
            success = f"{100 * sr['mean']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"
        cells = [fmt(s.get(m), d, k) for _, m, d, k in OUTCOMES]
        lines.append("| " + " | ".join([name, str(s["episodes"]), success, *cells]) + " |")
    return "\n".join(lines) + "\n"


def write_outcomes_csv(stats: Mapping[str, Mapping[str, Any]], path: Path) -> Path:
    """Per strategy and metric: mean, 95 % interval and n (success included)."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["strategy", "metric", "mean", "ci95_lo", "ci95_hi", "n"])
        for name in _ordered(stats):
            for metric in ("success", *TERMS, *(m for _, m, *_ in OUTCOMES)):
                s = stats[name].get(metric) or {}
                lo, hi = s.get("ci95") or (None, None)
                w.writerow([name, metric, s.get("mean"), lo, hi, s.get("n")])
    return path


def generate(rows: Sequence[Row], sweep_rows: Sequence[Row], out_dir: str | Path) -> dict:
    """Write the table, outcomes, figures and rows into ``out_dir``; returns the paths."""
    from twin.table1_figures import evolution_figure, sweep_figure  # matplotlib: on use only

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    shapes = regular_shapes()
    stats = strategy_stats(rows)
    md = out / "table1.md"
    md.write_text(
        "# Table I, regenerated in the twin\n\nStrategies: mean ± half-width of the 95 % "
        "t interval over episodes of the herding-phase means; cohesiveness in %.\n\n"
        + table1_markdown(shapes, stats)
        + "\n## Outcomes\n\nSuccess with its 95 % Wilson interval.\n\n"
        + outcomes_markdown(stats)
    )
    paths = {
        "table1_md": md,
        "table1_csv": write_table1_csv(shapes, stats, out / "table1.csv"),
        "outcomes_csv": write_outcomes_csv(stats, out / "outcomes.csv"),
    }
    if rows:
        paths["evolution_seed"] = evolution_figure(rows, out / "cohesion_evolution_seed.png", False)
        paths["evolution_mean"] = evolution_figure(rows, out / "cohesion_evolution_mean.png", True)
    if sweep_rows:
        paths["sweep"] = sweep_figure(sweep_rows, out / "sweep.png")
    data = {
        "episodes": [dict(ReportRow.of(r).fields) for r in rows],
        "sweep": [dict(ReportRow.of(r).fields) for r in sweep_rows],
        "stats": stats,
    }
    paths["episodes"] = out / "episodes.json"
    paths["episodes"].write_text(json.dumps(data, indent=1, default=_jsonable))
    return paths


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"not JSON-able: {type(v).__name__}")


def run_rows(
    seeds: tuple[int, int],
    strategies: Sequence[str],
    particles: tuple[int, int],
    params: Mapping[str, Sequence[Any]],
    *,
    store: str | Path | None = None,
    workers: int | None = None,
    task: str = "twin.rollout:run_episode",
    progress: Callable[[Any], None] | None = None,
) -> list[dict[str, Any]]:
    """Episode rows of seeds x strategies x the ``params`` grid.

    With ``store`` the batch engine runs them in worker processes; the job's idempotency key
    is derived from the arguments, so the same call on the same store resumes (or reuses) the
    job instead of starting over. Without ``store`` they run one after another in this
    process (tiny runs, tests), with the same per-seed particle counts as the engine.

    Raises:
        twin.batch.BatchError: a bad job specification (from the engine).
    """
    from twin.batch import EvaluationEngine, JobSpec
    from twin.batch.spec import expand

    what = {"seeds": list(seeds), "strategies": list(strategies), "particles": list(particles),
            "params": {k: list(v) for k, v in params.items()}, "task": task}  # fmt: skip
    key = "table1-" + hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:32]
    spec = JobSpec(seeds=seeds, strategies=tuple(strategies), particles=particles,
                   params=dict(params), task=task, idempotency_key=key)  # fmt: skip
    if store is None:
        module, _, fn_name = task.partition(":")
        fn = getattr(importlib.import_module(module), fn_name)
        rows = []
        for t in expand(spec):
            row = dict(fn(t.seed, t.strategy, t.particles, dict(t.params)))
            row["params"] = dict(t.params)
            rows.append(row)
        return rows
    with EvaluationEngine(store, workers=workers) as engine:
        info = engine.submit(spec)
        status = engine.run(info.id, progress=progress)
        results = status.results or engine.results(info.id)
    return list(results["episodes"])
