"""`sheepdog robot` runs the one loop: its dry run (the twin executing the TCP poses and times
RTDE would get) gives the demo's action trace for the same scenario and mode, and on the
example config as shipped the full task ends with every particle in the box and the tools
released (seed 0: 29 actions, every one the same in both runs; a tool a herd left down is
parked before a check in both, so the camera sees the same table)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sheepdog.cli import main
from twin.episode import EpisodeConfig
from twin.rollout import EpisodeRunner


@pytest.mark.slow
def test_the_example_dry_run_ends_in_the_box_with_the_demo_action_trace(example_path, tmp_path):
    report = tmp_path / "robot.json"
    assert main(["robot", "--config", str(example_path), "--report", str(report)]) == 0
    robot = json.loads(report.read_text())
    # the example's [twin]: seed 0, 74 particles, blob, kinematic
    demo = EpisodeRunner(EpisodeConfig(seed=0, particles=74, layout="blob", mode="kinematic")).run()
    demo_row = demo.row
    # the dry run on the example as shipped: the whole task, every particle in, a release
    assert robot["live"] is False and robot["stopped"] is None
    assert robot["stop_reason"] == "done" and robot["finished"] is not None
    assert robot["particles_in_box"] == robot["particles_total"] == 74
    assert robot["action_trace"][-1]["action"] == "release"
    assert demo_row["stop_reason"] == "done" and demo_row["particles_in_box"] == 74
    a, b = demo_row["action_trace"], robot["action_trace"]
    assert [(x["action"], x["arm"]) for x in a] == [(x["action"], x["arm"]) for x in b]
    assert {x["action"] for x in a} >= {"grasp", "herd", "push", "check", "release"}
    for x, y in zip(a, b, strict=True):
        assert ("stroke" in x) == ("stroke" in y)
        if "stroke" in x:
            px, py = np.array(x["stroke"]["poses"]), np.array(y["stroke"]["poses"])
            assert px.shape == py.shape
            assert np.abs(px[:, :3] - py[:, :3]).max() < 1e-3  # tooltip within 1 mm
            half_bar = 0.05  # a crossbar end moves by the yaw difference times 5 cm
            assert half_bar * np.abs(px[:, 3] - py[:, 3]).max() < 1e-3
            assert x["stroke"]["times"] == pytest.approx(y["stroke"]["times"], rel=0.01, abs=1e-3)
    for key in ("particles_total", "on_table_trace", "in_box_trace", "cohesion_trace"):
        assert robot[key] == demo_row[key]
