"""docker/: the files are consistent (no Docker engine runs here, so nothing is built)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sheepdog.cli import main

DOCKER = Path(__file__).resolve().parents[2] / "docker"


def test_dockerfile_is_slim_non_root_with_a_healthcheck():
    text = (DOCKER / "Dockerfile").read_text()
    assert "FROM python:3.11-slim" in text
    assert "USER sheepdog" in text and "useradd" in text
    assert "HEALTHCHECK" in text and "/healthz" in text
    for target in ("AS service", "AS executor"):
        assert target in text


def test_compose_has_service_executor_and_ursim():
    yaml = pytest.importorskip("yaml")
    doc = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    services = doc["services"]
    assert set(services) == {"service", "executor", "ursim"}
    assert services["ursim"]["image"] == "universalrobots/ursim_cb3"
    assert services["ursim"]["environment"]["ROBOT_MODEL"] == "UR3"
    assert set(services["executor"]["depends_on"]) == {"ursim"}  # it plans in-process
    for vol in services["executor"]["volumes"]:
        assert (DOCKER / vol.split(":")[0]).exists()


def test_rehearsal_config_validates_for_live(capsys):
    assert main(["robot", "--config", str(DOCKER / "cell.ursim.toml"), "--live", "--check"]) == 0


@pytest.mark.slow
def test_rehearsal_config_dry_runs_on_the_replayed_frame(tmp_path, capsys):
    """The rehearsal config: the loop acts on the replayed frame
    (the left arm, the only one, grasps its tool for the planned stroke), then the directory
    is exhausted: a CameraFault latches the stop, the run ends (exit 1, no traceback) and the
    report names the fault."""
    pytest.importorskip("planner.pipeline")
    text = (DOCKER / "cell.ursim.toml").read_text()
    text = text.replace('"/data/frames"', json.dumps(str(DOCKER / "frames")))
    text = text.replace('latch_file = "/home/sheepdog/stop.json"', 'latch_file = ""')
    cfg = tmp_path / "cell.toml"
    cfg.write_text(text)
    report = tmp_path / "r.json"
    code = main(["robot", "--config", str(cfg), "--cycles", "2", "--report", str(report)])
    err = capsys.readouterr().err
    assert code == 1 and "exhausted" in err and "Traceback" not in err
    row = json.loads(report.read_text())
    assert row["live"] is False and row["finished"] is None
    assert row["stopped"].startswith("CameraFault") and "exhausted" in row["stopped"]
    assert row["stop_reason"] == f"stopped: {row['stopped']}" and not row["success"]
    trace = row["action_trace"]
    assert [(a["action"], a["arm"]) for a in trace] == [("grasp", "left")]
    assert trace[0]["delivered"] == 0 and "no observation after" in trace[0]["reason"]
