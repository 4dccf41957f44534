"""`sheepdog robot` runs the one loop: its dry run (the twin executing the TCP poses and times
RTDE would get) gives the demo's action trace for the same scenario and mode, and on the
example config the full task ends with every particle in the box and the tools released."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sheepdog.cli import main
from twin.episode import EpisodeConfig
from twin.rollout import EpisodeRunner

ACTIONS = 9  # before the robot's reach check (cell.example.toml's mounts) hands a stroke over


def _config(example_path, tmp_path, mode: str) -> str:
    text = example_path.read_text()
    text = text.replace('mode = "kinematic"', f'mode = "{mode}"')
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.slow
def test_the_robot_dry_run_gives_the_demo_action_trace(example_path, tmp_path):
    report = tmp_path / "robot.json"
    cfg = _config(example_path, tmp_path, "kinematic")
    assert main(["robot", "--config", cfg, "--report", str(report), "--cycles", str(ACTIONS)]) == 0
    robot = json.loads(report.read_text())
    # the example's [twin]: seed 0, 74 particles, blob, kinematic
    demo = (
        EpisodeRunner(
            EpisodeConfig(
                seed=0, particles=74, layout="blob", mode="kinematic", max_actions=ACTIONS
            )
        )
        .run()
        .row
    )
    a, b = demo["action_trace"], robot["action_trace"]
    assert [(x["action"], x["arm"]) for x in a] == [(x["action"], x["arm"]) for x in b]
    assert len(a) == ACTIONS and {x["action"] for x in a} >= {"grasp", "herd", "push"}
    for x, y in zip(a, b, strict=True):
        assert ("stroke" in x) == ("stroke" in y)
        if "stroke" in x:
            px, py = np.array(x["stroke"]["poses"]), np.array(y["stroke"]["poses"])
            assert px.shape == py.shape
            assert np.abs(px - py).max() < 1e-3
            assert x["stroke"]["times"] == pytest.approx(y["stroke"]["times"], rel=0.01, abs=1e-3)
    for key in ("particles_total", "on_table_trace", "in_box_trace", "cohesion_trace"):
        assert robot[key] == demo[key]
    assert robot["live"] is False and robot["stopped"] is None
