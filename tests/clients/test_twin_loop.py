"""The whole loop against the twin backend (kinematic mode, 74 particles, a couple of cycles).

The first test plans with a test double reading the twin's true state, so it checks the
chain camera -> executor -> TCP poses (base frames) -> twin independently of the service:
the twin must receive exactly the planned table-frame path. The second runs the real
command, with the planning service in-process, as ``sheepdog robot`` does.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from clients.camera import open_camera
from clients.config import parse_config
from clients.executor import Executor
from clients.planning import PlanResult
from clients.safety import SafetyGuard, StopLatch
from clients.twin_backend import TwinBackend
from sheepdog.cli import main


class TowardGate:
    """Plans a short straight stroke through the pile's centroid toward the gate."""

    def __init__(self, backend):
        self.backend = backend
        self.planned = []
        self.images = 0

    def plan_image(self, image, H, start=None):
        assert image.shape == (480, 640, 3) and H.shape == (3, 3)
        self.images += 1
        obs = self.backend.last_observation
        pts = obs.particles[obs.on_table][:, :2]
        c = pts.mean(axis=0)
        gate = np.array([0.20, 0.0])
        d = (gate - c) / np.linalg.norm(gate - c)
        xy = np.linspace(c - 0.09 * d, c + 0.03 * d, 13)
        states = np.column_stack([xy, np.full(13, np.arctan2(d[1], d[0]))])
        self.planned.append(states)
        return PlanResult("herd", 0.5, states, "optimal", 0.1, ())

    def plan_particles(self, centres, radius, start=None):
        raise AssertionError("scene = image in the example config")


def test_loop_against_the_twin(example_dict):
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
        planner = TowardGate(be)
        camera = open_camera(cfg.camera, be.cell)
        report = Executor(cfg, be, camera, planner, guard, latch).run(2)
        end = be.last_observation.particles
    assert report.stopped is None and report.finished == "cycles" and not report.live
    assert planner.images == 2
    names = [a.name for a in sent]
    assert names == ["grasp", "push", "push", "release"]
    for action, states in zip([a for a in sent if a.name == "push"], planner.planned, strict=True):
        # what reached the twin is the planned path, after two rigid transforms and back
        np.testing.assert_allclose(action.path, states[:, :2], atol=1e-9)
        np.testing.assert_allclose(action.headings, states[:, 2], atol=1e-9)
    moved = np.linalg.norm(end[:, :2] - start[:, :2], axis=1)
    assert moved.max() > 0.005  # the strokes pushed particles


@pytest.mark.slow
def test_cli_dry_run_with_the_in_process_service(example_path, tmp_path, capsys):
    pytest.importorskip("planner.pipeline")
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
