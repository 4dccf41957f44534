"""`sheepdog robot` runs the one loop: its dry run (the twin executing the TCP poses and times
RTDE would get) follows the demo's episode for the same scenario in arms mode, and on the
example config as shipped the full task ends with every particle in the box and the tools
released. Both park a tool before every image (the twin: an arm that hides the table; the
robot: every tool left down, and every tool a stroke lifted at its end), so the first
actions are the same stroke for stroke (seed 0: the grasp and two herds); after that the
two twins drift apart by the last bits of the poses' round trip through the base frames
(about 1e-16 m), which the herds' contacts amplify."""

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
    # the example's [twin]: seed 0, 74 particles, blob, arms (the UR3s)
    demo = EpisodeRunner(EpisodeConfig(seed=0, particles=74, layout="blob", mode="arms")).run()
    demo_row = demo.row
    # the dry run on the example as shipped: the whole task, every particle in, a release
    assert robot["live"] is False and robot["stopped"] is None
    assert robot["stop_reason"] == "done" and robot["finished"] is not None
    assert robot["particles_in_box"] == robot["particles_total"] == 74
    assert robot["action_trace"][-1]["action"] == "release"
    assert demo_row["stop_reason"] == "done" and demo_row["particles_in_box"] == 74
    a, b = demo_row["action_trace"][:SAME], robot["action_trace"][:SAME]
    assert [(x["action"], x["arm"]) for x in a] == [(x["action"], x["arm"]) for x in b]
    assert [x["action"] for x in a] == ["grasp", "herd", "herd"]
    for x, y in zip(a, b, strict=True):
        assert x["sim_time_s"] == pytest.approx(y["sim_time_s"], abs=1e-6)  # parks included
        if "stroke" in x:
            px, py = np.array(x["stroke"]["poses"]), np.array(y["stroke"]["poses"])
            assert px.shape == py.shape
            assert np.abs(px[:, :3] - py[:, :3]).max() < 1e-4  # tooltip within 0.1 mm
            assert np.abs(px[:, 3] - py[:, 3]).max() < 1e-4
            assert x["stroke"]["times"] == pytest.approx(y["stroke"]["times"], abs=1e-3)
    for key in ("on_table_trace", "in_box_trace"):
        assert robot[key][:SAME] == demo_row[key][:SAME]


SAME = 3
"""Actions of seed 0 the dry run and the demo run stroke for stroke alike (see above). Before
the robot parked as the twin does, the first herd already took 2.1 s less in the dry run and
the second was planned 5.6 mm away; the third herd's stroke is still the same, but its
settling can already end a few physics steps apart."""
