"""The typed episode row (``twin.report_row.ReportRow``) the aggregates, Table I, the plots and
the CSV export read: parsed once, frozen, and the rows written are unchanged."""

from __future__ import annotations

import csv
import dataclasses

import pytest

from twin.batch.aggregate import aggregate
from twin.batch.export import write_csv
from twin.report_row import CohesionFigures, ReportRow
from twin.table1 import strategy_stats

ROW = {  # the spec's report.json fields (values made up), plus a planner field and params
    "seed": 7,
    "strategy": "herd",
    "particles_total": 80,
    "particles_in_box": 78,
    "success": False,
    "actions": 21,
    "sim_time_s": 64.5,
    "wall_time_s": 20.25,
    "cohesion": {
        "initial": 0.61,
        "final": 0.7,
        "mean": 0.72,
        "min": 0.6,
        "peak": 0.81,
        "density_mean": 0.66,
        "regularity_mean": 0.9,
        "herding_observations": 12,
    },
    "clusters_max": 2,
    "cohesion_trace": [0.61, None, 0.8],
    "density_trace": [0.5, 0.6, None],
    "regularity_trace": [0.9, 0.91, 0.92],
    "action_trace": [{"action": "grasp", "arm": "left"}],
    "planner": "rules",
    "params": {"harmonics": 5},
}


def test_a_row_parses_into_typed_fields():
    r = ReportRow.of(ROW)
    assert (r.seed, r.strategy, r.success, r.particles_total, r.particles_in_box) == (
        7, "herd", False, 80, 78,
    )  # fmt: skip
    assert (r.actions, r.sim_time_s, r.wall_time_s, r.clusters_max) == (21, 64.5, 20.25, 2)
    assert r.cohesion == CohesionFigures(0.61, 0.7, 0.72, 0.6, 0.81, 0.66, 0.9)
    assert r.cohesion_trace == (0.61, None, 0.8) and r.density_trace == (0.5, 0.6, None)
    assert r.delivered_fraction == pytest.approx(78 / 80)
    assert r.param("harmonics") == 5 and r.param("farthest_points") is None
    assert dict(r.fields) == ROW and ReportRow.of(r) is r


def test_the_row_is_frozen_and_keeps_no_reference_to_the_dict():
    row = dict(ROW, params={"harmonics": 5})
    r = ReportRow.of(row)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.success = True  # type: ignore[misc]
    with pytest.raises(TypeError):
        r.params["harmonics"] = 8  # type: ignore[index]
    row["particles_in_box"] = 0
    assert r.particles_in_box == 78 and r.fields["particles_in_box"] == 78


@pytest.mark.parametrize(
    ("key", "value"),
    [("actions", "many"), ("actions", True), ("sim_time_s", float("nan")), ("seed", 1.5),
     ("cohesion", None), ("cohesion", [1, 2]), ("cohesion_trace", "x"), ("params", 3)],
)  # fmt: skip
def test_a_missing_or_mistyped_field_reads_as_none(key, value):
    r = ReportRow.of(dict(ROW, **{key: value}))
    got = {
        "actions": r.actions, "sim_time_s": r.sim_time_s, "seed": r.seed,
        "cohesion": r.cohesion.mean, "cohesion_trace": r.cohesion_trace or None,
        "params": dict(r.params) or None,
    }[key]  # fmt: skip
    assert got is None


def test_a_row_that_is_not_an_object_is_refused():
    with pytest.raises(TypeError, match="JSON object"):
        ReportRow.of([1, 2, 3])  # type: ignore[arg-type]


def test_no_alias_spellings_are_read():
    """Only the spec's ``cohesion.density_mean`` is the density (an old row's top-level
    ``density.mean`` is not read as one)."""
    old = dict(ROW, cohesion={"mean": 0.7}, density={"mean": 0.5}, regularity={"mean": 0.9})
    agg = aggregate([old])["herd"]
    assert agg["density"]["n"] == 0 and agg["regularity"]["n"] == 0
    assert agg["cohesiveness"]["mean"] == pytest.approx(0.7)


def test_aggregates_and_table1_read_dicts_and_rows_alike():
    rows = [dict(ROW, seed=s, cohesion=dict(ROW["cohesion"], mean=0.5 + s / 10)) for s in range(3)]
    a, b = aggregate(rows), aggregate([ReportRow.of(r) for r in rows])
    assert a == b
    assert a["herd"]["cohesiveness"]["mean"] == pytest.approx(0.6)  # (0.5 + 0.6 + 0.7) / 3
    assert a["herd"]["density"]["mean"] == pytest.approx(0.66)
    assert strategy_stats(rows) == strategy_stats([ReportRow.of(r) for r in rows])


def test_the_csv_columns_are_the_rows_own_flattened_fields(tmp_path):
    path = write_csv([ROW, dict(ROW, seed=8, extra="x")], tmp_path / "e.csv")
    with path.open() as fh:
        reader = csv.reader(fh)
        header = next(reader)
        lines = list(reader)
    scalars = [k for k, v in ROW.items() if not isinstance(v, dict | list)]
    nested = [f"cohesion.{k}" for k in ROW["cohesion"]] + ["params.harmonics"]
    assert set(header) == set(scalars) | set(nested) | {"extra"}
    assert header.index("seed") < header.index("cohesion.initial") < header.index("extra")
    assert dict(zip(header, lines[1], strict=True))["cohesion.density_mean"] == "0.66"
    assert "cohesion_trace" not in header and "action_trace" not in header
