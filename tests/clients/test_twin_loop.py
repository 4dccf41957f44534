"""The robot executor against the twin backend (kinematic mode, 74 particles).

The first test hands ``RobotExecutor`` a stroke planned through the pile toward the gate, so it
checks the chain executor -> TCP poses (base frames) -> twin: the twin must receive exactly the
planned table-frame stroke at its times. The second runs the real command, the one loop, as
``sheepdog robot`` does.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from clients.camera import open_camera
from clients.config import parse_config
from clients.robot_executor import RobotExecutor
from clients.safety import SafetyGuard, StopLatch
from clients.twin_backend import TwinBackend
from planner.stroke.plan import assemble_stroke
from planner.stroke.value import Stroke
from planner.tasks.actions import Grasp, Release
from sheepdog.cli import main


def toward_gate(backend, arm: str) -> Stroke:
    """A push through the pile's centroid toward the gate (true state), planned as the loop
    plans a stroke (approach, lower, slide, lift)."""
    obs = backend.last_observation
    c = obs.particles[obs.on_table][:, :2].mean(axis=0)
    gate = np.array([0.20, 0.0])
    d = (gate - c) / np.linalg.norm(gate - c)
    path = np.linspace(c - 0.09 * d, c + 0.03 * d, 13)
    heading = np.full(13, np.arctan2(d[1], d[0]))
    return assemble_stroke(arm, "push", path, heading, backend.cell.config.motion)


def test_robot_executor_against_the_twin(example_dict):
    cfg = parse_config(example_dict)
    latch = StopLatch()
    guard = SafetyGuard(cfg)
    with TwinBackend(cfg, guard, latch) as be:
        sent = []
        step = be.cell.step

        def spy(action):
            sent.append(action)
            return step(action)

        be.cell.step = spy
        start = be.last_observation.particles.copy()
        camera = open_camera(cfg.camera, be.cell)
        ex = RobotExecutor(cfg, be, camera, guard, latch, settings=be.cell.config.motion)
        obs = ex.observe()
        assert obs.image.shape == (480, 640, 3) and obs.H_table_pixel.shape == (3, 3)
        ex.execute(Grasp("left"))
        planned = [toward_gate(be, "left"), None]
        ex.execute(planned[0])
        planned[1] = toward_gate(be, "left")
        ex.execute(planned[1])
        ex.execute(Release("left"))
        end = be.last_observation.particles
    assert not latch.tripped
    assert [a.name for a in sent] == ["grasp", "herd", "herd", "release"]
    for action, stroke in zip([a for a in sent if isinstance(a, Stroke)], planned, strict=True):
        # what reached the twin is the planned stroke, after two rigid transforms and back
        np.testing.assert_allclose(action.poses, stroke.poses, atol=1e-9)
        np.testing.assert_array_equal(action.times, stroke.times)
    moved = np.linalg.norm(end[:, :2] - start[:, :2], axis=1)
    assert moved.max() > 0.005  # the strokes pushed particles


@pytest.mark.slow
def test_cli_dry_run_two_actions(example_path, tmp_path, capsys):
    out = tmp_path / "report.json"
    code = main(["robot", "--config", str(example_path), "--cycles", "2", "--report", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    report = json.loads(out.read_text())
    assert report["live"] is False and report["stopped"] is None
    assert report["finished"] == report["stop_reason"] == "budget: actions"
    # the one loop's report: two decisions, the first stroke's arm grasping its tool first
    trace = report["action_trace"]
    assert report["actions"] == len(trace) == 2
    assert trace[0]["action"] == "grasp" and trace[1]["action"] in ("herd", "push")
    assert trace[0]["arm"] == trace[1]["arm"] and trace[0]["arm"] in ("left", "right")
    poses = np.array(trace[1]["stroke"]["poses"])
    assert poses.shape[0] >= 2 and poses.shape[1] == 4
    times = np.array(trace[1]["stroke"]["times"])
    assert times.shape == (poses.shape[0],) and np.all(np.diff(times) > 0)
    cohesion = [c for c in report["cohesion_trace"] if c is not None]
    assert len(cohesion) == 3 and all(0.0 <= c <= 1.0 for c in cohesion)
