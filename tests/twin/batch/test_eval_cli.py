"""`sheepdog eval`: outputs in the spec's shape, resumable job ids, exit codes."""

from __future__ import annotations

import json

import pytest

from sheepdog.cli import main

pytestmark = pytest.mark.timeout(120)
FAKE = "twin.batch.testing:fake_rollout"


def test_eval_writes_json_markdown_and_csv(tmp_path, capsys, spec_report_fields):
    out = tmp_path / "res" / "eval.json"
    rc = main(
        [
            "eval",
            "--seeds",
            "0:4",
            "--particles",
            "74:140",
            "--strategy",
            "herd",
            "--strategy",
            "direct",
            "--workers",
            "2",
            "--out",
            str(out),
            "--task",
            FAKE,
        ]
    )
    assert rc == 0
    data = json.loads(out.read_text())
    assert len(data["episodes"]) == 8 and set(data["aggregates"]) == {"herd", "direct"}
    for row in data["episodes"]:
        for key in spec_report_fields:
            assert key in row
        assert 74 <= row["particles_total"] <= 140
    assert {r["seed"] for r in data["episodes"]} == {0, 1, 2, 3}
    assert out.with_suffix(".md").read_text().count("| `") == 2
    assert len(out.with_suffix(".csv").read_text().splitlines()) == 9
    captured = capsys.readouterr()
    assert "rollout" in captured.err  # the progress bar
    assert "cohesiveness" in captured.out


def test_eval_sweeps_make_plots_and_a_failed_rollout_exits_one(tmp_path):
    out = tmp_path / "e.json"
    rc = main(
        [
            "eval",
            "--seeds",
            "0:4",
            "--param",
            "bad_seed=2,9",
            "--out",
            str(out),
            "--task",
            "twin.batch.testing:crashing_rollout",
            "--workers",
            "1",
            "--no-progress",
        ]
    )
    assert rc == 1
    data = json.loads(out.read_text())
    assert data["job"]["status"] == "partial"
    assert len(data["failures"]) == 1 and len(data["episodes"]) == 7
    assert (tmp_path / "e_bad_seed.png").exists()


def test_a_sweep_where_every_episode_succeeds_plots_and_exits_zero(tmp_path, capsys):
    """The reported defect, end to end: ``--param mode=arms,kinematic`` with 10/10 successes
    per value wrote the JSON, then crashed drawing a Wilson bar below its mean."""
    out = tmp_path / "e.json"
    argv = ["eval", "--seeds", "0:10", "--param", "mode=arms,kinematic", "--out", str(out)]
    rc = main([*argv, "--task", "twin.batch.testing:succeeding_rollout", "--workers", "2"])
    assert rc == 0
    data = json.loads(out.read_text())
    rate = data["aggregates"]["herd[mode=arms]"]["success_rate"]
    assert rate["mean"] == 1.0 and rate["ci95"][1] == 1.0
    assert (tmp_path / "e_mode.png").read_bytes()[:4] == b"\x89PNG"
    assert "Traceback" not in capsys.readouterr().err


def test_a_failing_plot_is_reported_and_keeps_the_exit_code(tmp_path, capsys, monkeypatch):
    """Results written, then plotting fails: a warning, the exit code of the rollouts."""
    import twin.batch.plots

    def broken(*a, **kw):
        raise ValueError("'yerr' must not contain negative values")

    monkeypatch.setattr(twin.batch.plots, "plot_sweeps", broken)
    out = tmp_path / "e.json"
    argv = ["eval", "--seeds", "0:2", "--param", "work_iters=0,1", "--out", str(out)]
    rc = main([*argv, "--task", FAKE, "--workers", "1", "--no-progress"])
    assert rc == 0
    assert len(json.loads(out.read_text())["episodes"]) == 4
    captured = capsys.readouterr()
    assert "sweep plots not written" in captured.err and "yerr" in captured.err
    assert "sweep plots failed (ValueError)" in captured.out


def test_eval_job_id_resumes_the_same_job(tmp_path):
    out = tmp_path / "e.json"
    calls = tmp_path / "calls"
    calls.mkdir()
    args = [
        "eval",
        "--seeds",
        "0:3",
        "--out",
        str(out),
        "--task",
        FAKE,
        "--job-id",
        "run1",
        "--param",
        f"calls_dir={calls}",
        "--no-progress",
        "--workers",
        "1",
    ]
    assert main(args) == 0
    assert main(args) == 0
    assert len(list(calls.iterdir())) == 3
    assert json.loads(out.read_text())["job"]["id"] == "run1"


@pytest.mark.parametrize(
    "argv",
    [
        ["eval"],
        ["eval", "--seeds", "5:2"],
        ["eval", "--seeds", "3:3"],
        ["eval", "--seeds", "a:b"],
        ["eval", "--seeds", "0:2", "--particles", "0:5"],
        ["eval", "--seeds", "0:2", "--particles", "73:140"],
        ["eval", "--seeds", "0:2", "--particles", "74:1001"],
        ["eval", "--seeds", "0:2", "--strategy", "teleport"],
        ["eval", "--seeds", "0:2", "--workers", "0"],
        ["eval", "--seeds", "0:2", "--backend", "slurm"],
        ["eval", "--seeds", "0:2", "--param", "novalue"],
        ["eval", "--seeds", "0:2", "--param", "k=1", "--param", "k=2"],
        ["eval", "--seeds", "0:2", "--task", "no_such_module_q:run"],
    ],
)
def test_bad_arguments_exit_two(argv, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "x.json")]) == 2
    assert capsys.readouterr().err.strip()
