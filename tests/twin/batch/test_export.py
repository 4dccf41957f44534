"""Exports: JSON in the spec's shape, CSV per episode, the Markdown table, sweep plots."""

from __future__ import annotations

import csv
import json

import pytest

from twin.batch.aggregate import aggregate
from twin.batch.export import flatten, markdown_table, write_all
from twin.batch.plots import plot_sweeps, swept_parameters
from twin.batch.testing import fake_rollout


def _rows(params_list=({},), strategies=("herd", "direct"), seeds=range(3)):
    rows = []
    for p in params_list:
        for s in strategies:
            for seed in seeds:
                r = fake_rollout(seed, s, 90, {})
                r["params"] = dict(p)
                rows.append(r)
    return rows


def test_write_all_writes_json_csv_and_markdown(tmp_path):
    rows = _rows()
    results = {"episodes": rows, "aggregates": aggregate(rows)}
    paths = write_all(results, tmp_path / "sub" / "eval.json")
    assert {p.name for p in paths.values()} == {"eval.json", "eval.csv", "eval.md"}
    data = json.loads(paths["json"].read_text())
    assert set(data) >= {"episodes", "aggregates"} and len(data["episodes"]) == 6
    with paths["csv"].open() as fh:
        lines = list(csv.DictReader(fh))
    assert len(lines) == 6
    assert float(lines[0]["cohesion.mean"]) == pytest.approx(rows[0]["cohesion"]["mean"])
    assert "cohesion_trace" not in lines[0]  # traces stay in the JSON
    md = paths["md"].read_text()
    for col in (
        "density",
        "regularity",
        "cohesiveness",
        "success",
        "delivered",
        "actions",
        "sim time (s)",
        "wall time (s)",
    ):
        assert col in md
    assert "`herd`" in md and "`direct`" in md


def test_markdown_cells_are_mean_plus_minus_std():
    rows = _rows(strategies=("herd",))
    table = markdown_table(aggregate(rows))
    line = next(x for x in table.splitlines() if x.startswith("| `herd`"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    actions = [r["actions"] for r in rows]
    mean = sum(actions) / len(actions)
    std = (sum((a - mean) ** 2 for a in actions) / (len(actions) - 1)) ** 0.5
    assert cells[8] == f"{mean:.1f} ± {std:.1f}"


def test_flatten_keeps_scalars_and_drops_lists():
    assert flatten({"a": {"b": 1, "c": [1]}, "d": "x"}) == {"a.b": 1, "d": "x"}


def test_json_export_refuses_nan(tmp_path):
    with pytest.raises(ValueError):
        write_all({"episodes": [], "aggregates": {"x": {"m": float("nan")}}}, tmp_path / "e.json")


def test_one_sweep_plot_per_swept_parameter(tmp_path):
    rows = _rows(
        params_list=[{"k": k, "mode": m} for k in (3, 5, 7) for m in ("a", "b")] + [],
        seeds=range(2),
    )
    for r in rows:  # a parameter with a single value is not swept
        r["params"]["fixed"] = 1
    assert set(swept_parameters(rows)) == {"k", "mode"}
    paths = plot_sweeps(rows, tmp_path, stem="e")
    assert sorted(p.name for p in paths) == ["e_k.png", "e_mode.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot_sweeps(_rows(), tmp_path / "none") == []


def test_sweep_plot_of_all_successes_draws_its_bars(tmp_path):
    """The defect: every episode a success made a Wilson bound below the mean 1.0, and
    matplotlib refused the negative error bar ("'yerr' must not contain negative values")."""
    rows = _rows(params_list=[{"mode": m} for m in ("arms", "kinematic")], seeds=range(10))
    for r in rows:
        r["success"] = True
    (path,) = plot_sweeps(rows, tmp_path, stem="e")
    assert path.name == "e_mode.png" and path.read_bytes()[:4] == b"\x89PNG"
