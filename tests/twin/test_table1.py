"""The Table I generator: regular shapes against the paper, statistics against hand values,
every row and column present, files written, the CLI, and a tiny real run."""

from __future__ import annotations

import csv
import json
import math

import pytest

from sheepdog.cli import main
from twin.table1 import (
    PAPER,
    PAPER_SHAPES,
    STRATEGIES,
    SWEEPS,
    column,
    generate,
    regular_shapes,
    run_rows,
    strategy_stats,
    table1_markdown,
)

FAKE = "twin.batch.testing:fake_rollout"


def _row(strategy: str, seed: int, coh: float, dens: float, reg: float, ok: bool) -> dict:
    return {
        "seed": seed,
        "strategy": strategy,
        "particles_total": 100,
        "particles_in_box": 100 if ok else 90,
        "success": ok,
        "actions": 10 + seed,
        "sim_time_s": 50.0,
        "wall_time_s": 5.0,
        "clusters_max": 1 + seed,
        "cohesion": {"mean": coh, "density_mean": dens, "regularity_mean": reg},
        "cohesion_trace": [0.4, coh, 0.8],
        "density_trace": [0.5, dens, None],
        "regularity_trace": [0.8, reg, 0.9],
        "params": {},
    }


ROWS = [_row(s, i, 0.6 + 0.2 * i, 0.8, 0.75 + 0.05 * i, i == 0) for s in STRATEGIES for i in (0, 1)]


def test_regular_shapes_match_the_papers_table() -> None:
    shapes = regular_shapes()
    assert list(shapes) == list(PAPER_SHAPES)
    for name, (d, r, c) in PAPER_SHAPES.items():
        got = shapes[name]
        assert got.density == pytest.approx(d, abs=1e-9)
        assert got.regularity == pytest.approx(r, abs=2e-3)  # the spec: 0.935 vs 0.934 printed
        assert got.cohesiveness == pytest.approx(c, abs=1.5e-3)


def test_stats_are_means_with_t_intervals() -> None:
    stats = strategy_stats(ROWS)
    assert list(stats) == list(STRATEGIES)
    coh = stats["herd"]["cohesiveness"]
    assert coh["mean"] == pytest.approx(0.7)
    half = 12.706 * math.sqrt(0.02) / math.sqrt(2)  # t(0.975, 1) * s / sqrt(n), s = 0.1414
    assert coh["ci95"] == pytest.approx([0.7 - half, 0.7 + half])
    assert stats["herd"]["success"]["mean"] == pytest.approx(0.5)
    assert stats["herd"]["delivered_fraction"]["mean"] == pytest.approx(0.95)
    assert stats["herd"]["clusters_max"]["mean"] == pytest.approx(1.5)


def test_markdown_has_every_row_and_column() -> None:
    md = table1_markdown(regular_shapes(), strategy_stats(ROWS))
    header = md.splitlines()[0]
    for col in (*PAPER_SHAPES, *STRATEGIES, *(f"paper: {k}" for k in PAPER)):
        assert f" {col} |" in header
    for term in ("density", "regularity", "cohesiveness (%)", "source", "episodes"):
        assert any(line.startswith(f"| {term} |") for line in md.splitlines())
    coh_line = next(line for line in md.splitlines() if line.startswith("| cohesiveness"))
    for figure in ("68.5", "62.4", "57.8", "70.1", "50.0", "46.7", "34.1", "70.0 ±"):
        assert figure in coh_line


def test_generate_writes_tables_and_figures(tmp_path) -> None:
    sweep = [  # all successes: the Wilson interval's top is 1.0 up to rounding
        dict(_row("herd", i, 0.7, 0.8, 0.8, True), params={key: v})
        for key, values in SWEEPS.items()
        for v in values
        for i in (0, 1)
    ]
    paths = generate(ROWS, sweep, tmp_path)
    for key in ("table1_md", "table1_csv", "outcomes_csv", "evolution_seed", "evolution_mean",
                "sweep", "episodes"):  # fmt: skip
        assert paths[key].exists() and paths[key].stat().st_size > 0
    with paths["table1_csv"].open() as fh:
        lines = list(csv.DictReader(fh))
    columns = len(PAPER_SHAPES) + len(STRATEGIES) + len(PAPER)
    assert len(lines) == 3 * columns
    herd = [x for x in lines if x["column"] == "herd" and x["term"] == "cohesiveness"][0]
    assert float(herd["mean"]) == pytest.approx(0.7) and herd["n"] == "2"
    outcomes = (tmp_path / "table1.md").read_text()
    assert "## Outcomes" in outcomes and "50 % [" in outcomes
    assert json.loads(paths["episodes"].read_text())["stats"]["herd"]["episodes"] == 2


def test_empty_and_missing_values_print_n_a(tmp_path) -> None:
    rows = [{"strategy": "herd", "seed": 0, "success": False, "cohesion": {"mean": None}}]
    md = table1_markdown(regular_shapes(), strategy_stats(rows))
    assert "n/a" in md
    paths = generate(rows, [], tmp_path)
    assert "sweep" not in paths and paths["table1_md"].exists()


def test_in_process_run_gives_one_row_per_seed_and_strategy() -> None:
    rows = run_rows((0, 2), ("herd", "landmark"), (74, 80), {}, task=FAKE)
    assert [(r["seed"], r["strategy"]) for r in rows] == [
        (0, "herd"), (0, "landmark"), (1, "herd"), (1, "landmark")
    ]  # fmt: skip
    assert rows[0]["particles_total"] == rows[1]["particles_total"]  # same scene per seed


def test_engine_run_matches_the_in_process_run(tmp_path) -> None:
    local = run_rows((0, 2), ("herd",), (74, 80), {}, task=FAKE)
    engine = run_rows((0, 2), ("herd",), (74, 80), {}, task=FAKE, store=tmp_path / "s.sqlite",
                      workers=1)  # fmt: skip
    key = ("seed", "particles_total", "particles_in_box", "actions")
    assert [[r[k] for k in key] for r in engine] == [[r[k] for k in key] for r in local]
    again = run_rows((0, 2), ("herd",), (74, 80), {}, task=FAKE, store=tmp_path / "s.sqlite")
    assert [r["task_id"] for r in again] == [r["task_id"] for r in engine]
    from twin.batch import EvaluationEngine

    assert len(EvaluationEngine(tmp_path / "s.sqlite").jobs()) == 1  # the job was reused


def test_cli_table1_writes_everything(tmp_path, capsys) -> None:
    out = tmp_path / "t1"
    code = main(["table1", "--seeds", "0:2", "--sweep-seeds", "0:1", "--in-process",
                 "--task", FAKE, "--out", str(out), "--no-progress"])  # fmt: skip
    assert code == 0
    for name in ("table1.md", "table1.csv", "outcomes.csv", "sweep.png",
                 "cohesion_evolution_seed.png", "cohesion_evolution_mean.png"):  # fmt: skip
        assert (out / name).exists()
    assert "paper: Manual" in capsys.readouterr().out


def test_cli_table1_runs_arms_mode_by_default_and_kinematic_as_its_own_column(tmp_path) -> None:
    common = ["--seeds", "0:2", "--no-sweep", "--in-process", "--task", FAKE, "--no-progress"]
    assert main(["table1", *common, "--out", str(tmp_path / "a")]) == 0
    rows = json.loads((tmp_path / "a" / "episodes.json").read_text())
    rows = rows["episodes"] if isinstance(rows, dict) else rows
    assert {r["params"]["mode"] for r in rows} == {"arms"}
    both = ["--mode", "arms", "--mode", "kinematic"]
    assert main(["table1", *common, *both, "--out", str(tmp_path / "b")]) == 0
    rows = json.loads((tmp_path / "b" / "episodes.json").read_text())
    rows = rows["episodes"] if isinstance(rows, dict) else rows
    assert sorted(column(r) for r in rows if r["strategy"] == "herd") == [
        "herd", "herd", "herd (kinematic)", "herd (kinematic)"
    ]  # fmt: skip
    assert "herd (kinematic)" in (tmp_path / "b" / "table1.md").read_text()


def test_cli_table1_rejects_bad_arguments(capsys) -> None:
    assert main(["table1", "--seeds", "5:2"]) == 2
    assert main(["table1", "--strategy", "sheep"]) == 2
    assert main(["table1", "--max-actions", "0"]) == 2


def test_tiny_real_run_fills_the_cohesion_terms() -> None:
    rows = run_rows((0, 1), ("mpc-direct",), (74, 74),
                    {"max_actions": [3], "ground_truth": [True], "layout": ["blob"],
                     "mode": ["kinematic"]})  # fmt: skip
    stats = strategy_stats(rows)["mpc-direct (kinematic)"]  # its own column (arms: default)
    for term in ("density", "regularity", "cohesiveness"):
        assert 0.0 < stats[term]["mean"] <= 1.0
    assert "n/a" not in table1_markdown(regular_shapes(), {"mpc-direct": stats}).split("\n")[5]
