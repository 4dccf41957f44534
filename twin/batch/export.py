"""Export of a job's results: JSON (spec shape), CSV (one row per episode), Markdown table."""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from twin.report_row import ReportRow

# (column title, aggregate metric, decimals, scale)
_TABLE = (
    ("density", "density", 3, 1.0),
    ("regularity", "regularity", 3, 1.0),
    ("cohesiveness", "cohesiveness", 3, 1.0),
    ("delivered", "particles_in_box", 1, 1.0),
    ("delivered %", "delivered_fraction", 1, 100.0),
    ("actions", "actions", 1, 1.0),
    ("sim time (s)", "sim_time_s", 1, 1.0),
    ("wall time (s)", "wall_time_s", 1, 1.0),
)


def flatten(row: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts to dotted keys (``cohesion.mean``); lists (the traces) are left out."""
    out: dict[str, Any] = {}
    for key, value in row.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        elif not isinstance(value, list | tuple):
            out[name] = value
    return out


def write_json(results: Mapping[str, Any], path: str | Path) -> Path:
    """``{"episodes": [...], "aggregates": {...}, ...}`` as indented JSON (NaN refused)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=1, allow_nan=False) + "\n")
    return path


def write_csv(episodes: Sequence[Mapping[str, Any] | ReportRow], path: str | Path) -> Path:
    """One line per episode (:class:`~twin.report_row.ReportRow`, every field as written),
    columns = union of the flattened keys in first-seen order."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    flat = [flatten(ReportRow.of(e).fields) for e in episodes]
    columns: dict[str, None] = {}
    for f in flat:
        columns.update(dict.fromkeys(f))
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(columns))
        writer.writeheader()
        writer.writerows(flat)
    return path


def _pm(stats: Mapping[str, Any] | None, decimals: int, scale: float) -> str:
    if not stats or stats.get("mean") is None:
        return "n/a"
    return f"{stats['mean'] * scale:.{decimals}f} ± {(stats['std'] or 0.0) * scale:.{decimals}f}"


def markdown_table(aggregates: Mapping[str, Mapping[str, Any]]) -> str:
    """One line per strategy (and parameter set): the paper's Table I columns (density,
    regularity, cohesiveness), success rate, particles delivered, actions, sim and wall time,
    each ``mean ± std`` over the episodes."""
    head = [
        "strategy",
        "episodes",
        *(t for t, *_ in _TABLE[:3]),
        "success",
        *(t for t, *_ in _TABLE[3:]),
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, agg in aggregates.items():
        sr = agg.get("success_rate") or {}
        n = agg.get("episodes", 0)
        if sr.get("mean") is None:
            success = "n/a"
        else:
            lo, hi = sr["ci95"] or (sr["mean"], sr["mean"])
            success = f"{100 * sr['mean']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"
        cells = [_pm(agg.get(m), d, s) for _, m, d, s in _TABLE]
        failed = f" ({agg['failed']} failed)" if agg.get("failed") else ""
        lines.append(
            "| "
            + " | ".join([f"`{label}`", f"{n}{failed}", *cells[:3], success, *cells[3:]])
            + " |"
        )
    return "\n".join(lines) + "\n"


def write_all(results: Mapping[str, Any], json_path: str | Path) -> dict[str, Path]:
    """Write ``FILE.json``, ``FILE.csv`` and ``FILE.md`` (same stem); returns the paths."""
    json_path = Path(json_path)
    md = json_path.with_suffix(".md")
    md.parent.mkdir(parents=True, exist_ok=True)
    md.write_text(
        "Mean ± std over episodes; success with its 95 % Wilson interval.\n\n"
        + markdown_table(results.get("aggregates", {}))
    )
    return {
        "json": write_json(results, json_path),
        "csv": write_csv(results.get("episodes", []), json_path.with_suffix(".csv")),
        "md": md,
    }
