"""Schemathesis' own command line, every check, against a real ``sheepdog serve``.

Bounded (5 examples per operation; no coverage phase, which test_schemathesis.py runs
in-process), on 127.0.0.1, and the server is stopped after. Two checks are swapped:
``positive_data_acceptance`` for the ``documented_rejections`` of
``schemathesis_rules.py`` (the same check with the document's own ``x-rejections``), and
``use_after_free`` is left out: the spec's ``DELETE /v1/evaluations/{id}`` *cancels* a
job, whose status and finished results stay readable (``GET`` answers 200
``"cancelled"``), where that check expects a deleted resource. And ``--checks all`` adds a
10 s response-time limit: tests assert no wall-clock times (a cold MPC solve of horizon
199 on a loaded machine takes longer), so that limit is set past the request timeout,
where it can never fire.
"""

from __future__ import annotations

import importlib.util
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("schemathesis") is None, reason="schemathesis not installed"
)
HERE = Path(__file__).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def served(tmp_path):
    port = _free_port()
    env = dict(
        os.environ,
        SHEEPDOG_WARM_UP="false",
        SHEEPDOG_WORKERS="2",
        SHEEPDOG_SOLVE_DEADLINE_S="30",  # a loaded CI machine must not turn into 503s
        SHEEPDOG_EVALUATION_WORKERS="1",
        SHEEPDOG_EVALUATION_TASK="twin.batch.testing:fake_rollout",
        SHEEPDOG_EVALUATIONS_DB=str(tmp_path / "jobs.sqlite"),
    )
    log = (tmp_path / "server.log").open("w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "sheepdog.cli", "serve", "--port", str(port)],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(600):
            if proc.poll() is not None:
                pytest.fail(f"server exited early: {(tmp_path / 'server.log').read_text()}")
            try:
                if httpx.get(base + "/healthz", timeout=1.0).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.1)
        else:
            pytest.fail("server did not come up")
        yield base, tmp_path
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


@pytest.mark.slow
def test_schemathesis_cli_every_check_against_sheepdog_serve(served):
    base, tmp = served
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]),
        SCHEMATHESIS_HOOKS="schemathesis_rules",
    )
    cmd = [
        sys.executable,
        "-m",
        "schemathesis.cli",
        "run",
        f"{base}/openapi.json",
        "--checks",
        "all",
        "--exclude-checks",
        "positive_data_acceptance,use_after_free",
        "--max-response-time",
        "600",  # past --request-timeout: the 10 s default of --checks all is a wall clock
        "--max-examples",
        "5",
        # the coverage phase (~900 boundary cases, minutes of MPC solves) runs in-process in
        # test_schemathesis.py; here the served app gets examples, fuzzing and stateful links
        "--phases",
        "examples,fuzzing,stateful",
        "--max-failures",
        "20",
        "--workers",
        "1",
        "--request-timeout",
        "180",  # above the solve deadline: a slow solve answers, it is not a network error
        "--seed",
        "20",
        "--suppress-health-check",
        "all",
        "--generation-database",
        "none",
        "--no-color",
    ]
    out = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True, timeout=900)
    report = out.stdout + out.stderr
    assert "documented_rejections" in report or out.returncode == 0, report[-4000:]
    assert out.returncode == 0, report[-6000:]
    assert "11 selected" in report, report[-2000:]  # every operation of the document ran
