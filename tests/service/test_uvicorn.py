"""A real ``sheepdog serve`` process on 127.0.0.1, spoken to over HTTP."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import httpx
import pytest


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def server():
    port = _free_port()
    env = dict(os.environ, SHEEPDOG_WARM_UP="false", SHEEPDOG_EVALUATIONS="false")
    proc = subprocess.Popen(
        [sys.executable, "-m", "sheepdog.cli", "serve", "--port", str(port)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(300):
            if proc.poll() is not None:
                out = proc.stdout.read().decode() if proc.stdout else ""
                pytest.fail(f"server exited early ({proc.returncode}): {out}")
            try:
                if httpx.get(base + "/healthz", timeout=1.0).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.1)
        else:
            pytest.fail("server did not come up")
        yield base
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_real_server_over_http(server, h):
    with httpx.Client(base_url=server, timeout=30.0) as c:
        assert c.get("/healthz").json() == {"status": "ok"}
        r = c.post(
            "/v1/analyze", json={"particles": h.pile(40).tolist(), "particle_radius": 0.0065}
        )
        assert r.status_code == 200
        assert r.json()["groups"][0]["particle_count"] == 40
        r = c.post(
            "/v1/cohesion",
            content=b'{"contour": NaN}',
            headers={"content-type": "application/json"},
        )
        assert r.status_code == 422
        assert r.headers["content-type"] == "application/problem+json"

        # a chunked upload (no Content-Length) past the 8 MiB default limit
        def chunks():
            for _ in range(9):
                yield b" " * (1024 * 1024)

        r = c.post("/v1/cohesion", content=chunks(), headers={"content-type": "application/json"})
        assert r.status_code == 413
        assert c.get("/docs").status_code == 200
        assert "sheepdog_http_requests_total" in c.get("/metrics").text


def test_serve_refuses_public_bind_without_key():
    env = {k: v for k, v in os.environ.items() if k != "SHEEPDOG_API_KEY"}
    out = subprocess.run(
        [sys.executable, "-m", "sheepdog.cli", "serve", "--host", "0.0.0.0", "--port", "1"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert "API key" in out.stderr
