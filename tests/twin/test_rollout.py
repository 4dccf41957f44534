"""The closed loop really herds particles into the box, and its report keeps the spec's schema."""

import json
from dataclasses import replace

import numpy as np
import pytest

from planner.errors import InvalidInput
from planner.tasks.rules import RuleSettings
from sheepdog.cli import main
from twin.cell import CellConfig
from twin.episode import EpisodeConfig
from twin.rollout import EpisodeRunner, run_episode

SPEC_FIELDS = {
    "seed": int,
    "strategy": str,
    "particles_total": int,
    "particles_in_box": int,
    "success": bool,
    "actions": int,
    "sim_time_s": float,
    "wall_time_s": float,
    "cohesion": dict,
    "clusters_max": int,
    "cohesion_trace": list,
    "action_trace": list,
}


def check_schema(row: dict) -> None:
    for key, typ in SPEC_FIELDS.items():
        assert isinstance(row[key], typ), key
    assert set(row["cohesion"]) >= {"initial", "final", "mean", "min", "peak"}
    for entry in row["action_trace"]:
        assert {"action", "arm"} <= set(entry)
    json.dumps(row, allow_nan=False)  # strict JSON: no NaN leaks into the report


@pytest.mark.slow
def test_short_episode_moves_particles_into_the_box():
    result = EpisodeRunner(
        EpisodeConfig(seed=3, particles=74, layout="blob", max_actions=8, mode="kinematic")
    ).run()
    row = result.row
    check_schema(row)
    assert row["particles_in_box"] > 0
    assert row["actions"] <= 8
    # the end's accounting: 8 actions cannot deliver all 74, so some are still on the table
    assert row["particles_on_table"] > 0 and row["particles_lost"] >= 0
    total = row["particles_in_box"] + row["particles_on_table"] + row["particles_lost"]
    assert total == row["particles_total"] == 74
    kinds = [a["action"] for a in row["action_trace"]]
    assert kinds[0] == "grasp"
    assert {"herd", "push"} & set(kinds)
    # Each executed motion's path starts on the table and stays inside the reachable region.
    for a in result.actions:
        if a.path is not None:
            assert np.all(np.isfinite(a.path))
            assert a.path[:, 0].max() <= 0.20 + 0.03 + 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["herd", "direct"])
def test_both_strategies_run_an_episode(strategy):
    params = {"mode": "kinematic", "max_actions": 3, "ground_truth": True}
    row = run_episode(7, strategy, 74, params)
    check_schema(row)
    assert row["strategy"] == strategy
    assert row["actions"] == 3


def test_rules_params_reach_the_task_planner():
    cfg = EpisodeConfig(seed=0, particles=74, params={"rules.clear_residue_first": True})
    rules = EpisodeRunner(cfg).task_settings.rules
    assert rules.clear_residue_first is True
    assert rules.near_gate_m == RuleSettings().near_gate_m  # the others keep their defaults
    for bad, match in (
        ({"rules.no_such_rule": 1}, "unknown rule"),
        ({"rules.few_particles": -1}, "few_particles"),
    ):
        with pytest.raises(InvalidInput, match=match):
            EpisodeRunner(EpisodeConfig(seed=0, particles=74, params=bad))


def test_run_episode_rejects_unknown_strategy():
    with pytest.raises(ValueError, match="unknown strategy"):
        run_episode(0, "teleport", 74, {"max_actions": 1})


@pytest.mark.slow
def test_demo_command_writes_report_summary_and_video(tmp_path):
    code = main(["demo", "--mode", "kinematic", "--particles", "74", "--max-actions", "3",
                 "--out", str(tmp_path)])  # fmt: skip
    assert code in (0, 1)
    row = json.loads((tmp_path / "report.json").read_text())
    check_schema(row)
    assert code == (0 if row["success"] else 1)
    assert (tmp_path / "summary.png").stat().st_size > 10_000
    assert (tmp_path / "episode.gif").stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv",
    [
        ["demo", "--particles", "12"],
        ["demo", "--strategy", "teleport"],
        ["demo", "--layout", "spiral"],
        ["demo", "--max-actions", "0"],
        ["demo", "--planner", "llm"],
    ],
)
def test_demo_bad_arguments_exit_two(argv, tmp_path):
    assert main([*argv, "--out", str(tmp_path)]) == 2


def test_arms_is_the_default_mode_of_demo_eval_and_table1():
    import argparse

    from sheepdog.commands import demo, table1

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    demo.register(sub)
    table1.register(sub)
    assert parser.parse_args(["demo"]).mode == "arms"
    assert parser.parse_args(["demo", "--mode", "kinematic"]).mode == "kinematic"
    assert EpisodeConfig().mode == "arms"  # eval's rollouts without --param mode=...


@pytest.mark.slow
def test_arms_mode_hands_a_motion_to_the_arm_that_can_reach_it(monkeypatch):
    # The sideways-turned mounts (planner.cell_layout) let each UR3 reach 97.6 % of the table,
    # so no early herd of a short episode is out of the left arm's reach any more; the left
    # arm's reach is cut away here (its stroke checks fail as an unreachable pose would) and
    # the right arm's real kinematics must take the herd, after the rollout fetches its tool.
    from planner.feasibility import StrokeCheck
    from twin.arms import ArmRig
    from twin.errors import UnreachablePose

    check, reachable = ArmRig.stroke_check, ArmRig.check_reachable
    why = "the left arm cannot reach tool pose (its reach cut away by the test)"

    def stroke_check(self, arm, poses):
        return StrokeCheck(arm, False, why, None) if arm == "left" else check(self, arm, poses)

    def check_reachable(self, arm, poses):
        if arm == "left":
            raise UnreachablePose(why)
        return reachable(self, arm, poses)

    monkeypatch.setattr(ArmRig, "stroke_check", stroke_check)
    monkeypatch.setattr(ArmRig, "check_reachable", check_reachable)
    row = run_episode(0, "herd", 140, {"mode": "arms", "max_actions": 2})
    trace = [(a["action"], a["arm"]) for a in row["action_trace"]]
    assert trace[:3] == [("grasp", "left"), ("grasp", "right"), ("herd", "right")]
    handover = row["action_trace"][1]
    assert handover["source"] == "rollout"
    assert "handing the herd to the right arm: the left arm cannot reach" in handover["reason"]


def test_an_action_the_cell_keeps_refusing_ends_the_episode(monkeypatch):
    from planner.stroke import Stroke
    from planner.tasks.actions import Herd, Push
    from twin.cell import HerdingCell
    from twin.errors import UnreachablePose
    from twin.rollout import MAX_REFUSALS

    step = HerdingCell.step

    def refusing(self, action):
        if isinstance(action, Herd | Push | Stroke):
            raise UnreachablePose("no arm can follow this path")
        return step(self, action)

    monkeypatch.setattr(HerdingCell, "step", refusing)
    config = EpisodeConfig(seed=3, particles=74, max_actions=20, mode="kinematic")
    result = EpisodeRunner(config).run()
    assert result.row["stop_reason"] == "refused: no arm can follow this path"
    assert [a["action"] for a in result.row["action_trace"]] == ["grasp"]
    assert len(result.observations) == 1 + MAX_REFUSALS


def _without_wall(row: dict) -> dict:
    out = {k: v for k, v in row.items() if k != "wall_time_s"}
    out["action_trace"] = [
        {k: v for k, v in a.items() if k != "mpc_solve_s"} for a in row["action_trace"]
    ]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("renderer", ["raster", "tiny"])
def test_same_seed_same_report_row(renderer):
    # perception from the image with either renderer: two runs agree in everything but time
    config = EpisodeConfig(seed=5, particles=74, layout="blob", max_actions=4, mode="kinematic")
    cell_config = CellConfig(renderer=renderer)
    rows = [EpisodeRunner(config, cell_config).run().row for _ in range(2)]
    assert rows[0]["actions"] > 0
    assert _without_wall(rows[0]) == _without_wall(rows[1])


@pytest.mark.slow
def test_ground_truth_episodes_render_only_for_the_video(monkeypatch):
    from twin.camera import TopDownCamera

    calls = []
    original = TopDownCamera.render

    def counting(self, client, renderer=None):
        calls.append(renderer)
        return original(self, client, renderer)

    monkeypatch.setattr(TopDownCamera, "render", counting)
    base = EpisodeConfig(seed=2, particles=74, layout="blob", max_actions=3, ground_truth=True,
                         mode="kinematic")  # fmt: skip
    plain = EpisodeRunner(base).run().row
    assert calls == []
    video = EpisodeRunner(replace(base, record_frames=True)).run().row
    assert len(calls) >= 3
    assert _without_wall(plain) == _without_wall(video)  # the frames were never read
