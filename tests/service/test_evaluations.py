"""``/v1/evaluations`` with the real engine (SQLite store, worker process) on a fake rollout."""

from __future__ import annotations

import time

import pytest

FAKE = "twin.batch.testing:fake_rollout"


@pytest.fixture
def eval_client(make_client, tmp_path):
    return make_client(
        evaluations=True,
        evaluations_db=str(tmp_path / "jobs.sqlite"),
        evaluation_workers=1,
        evaluation_task=FAKE,
    )


def _wait(client, job_id, timeout_s=90.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        body = client.get(f"/v1/evaluations/{job_id}").json()
        if body["status"] in ("completed", "partial", "failed", "cancelled"):
            return body
        time.sleep(0.1)
    pytest.fail(f"job {job_id} did not finish: {body}")


def test_submit_poll_and_results(eval_client):
    r = eval_client.post(
        "/v1/evaluations",
        json={"seeds": [0, 3], "strategies": ["herd", "direct"], "particles": [74, 90]},
    )
    assert r.status_code == 202, r.text
    created = r.json()
    assert created["status"] in ("queued", "running")
    body = _wait(eval_client, created["id"])
    assert body["status"] == "completed"
    assert body["progress"] == {"done": 6, "total": 6}
    episodes = body["results"]["episodes"]
    assert sorted((e["seed"], e["strategy"]) for e in episodes) == sorted(
        (s, st) for s in range(3) for st in ("herd", "direct")
    )
    assert all(74 <= e["particles_total"] <= 90 for e in episodes)
    assert set(body["results"]["aggregates"]) == {"herd", "direct"}


def test_idempotency_key_returns_the_same_job(eval_client):
    body = {"seeds": [0, 1], "idempotency_key": "abc"}
    a = eval_client.post("/v1/evaluations", json=body).json()
    b = eval_client.post("/v1/evaluations", json=body).json()
    assert a["id"] == b["id"]
    r = eval_client.post("/v1/evaluations", json={"seeds": [0, 2], "idempotency_key": "abc"})
    assert r.status_code == 409


def test_cancel_and_unknown_ids(eval_client, h):
    r = eval_client.post("/v1/evaluations", json={"seeds": [0, 400], "particles": [74, 74]})
    job = r.json()["id"]
    r = eval_client.delete(f"/v1/evaluations/{job}")
    assert r.status_code == 200
    assert r.json()["status"] in ("cancelled", "partial", "completed")
    assert _wait(eval_client, job)["status"] in ("cancelled", "partial", "completed")
    for method in ("get", "delete"):
        r = getattr(eval_client, method)("/v1/evaluations/nope")
        assert r.status_code == 404
        h.problem_of(r)
    r = eval_client.get("/v1/evaluations/bad%20id!")
    assert r.status_code == 422


@pytest.mark.parametrize(
    "body",
    [
        {"seeds": [5, 2]},
        {"seeds": [0, 2], "strategies": ["sheep"]},
        {"seeds": [0, 2], "strategies": ["herd", "herd"]},
        {"seeds": [0, 2], "particles": [140, 100]},
        {"seeds": [0, 2], "particles": [73, 100]},
        {"seeds": [0, 2], "particles": [74, 1001]},
        {"seeds": [0, 2], "strategies": []},
        {"seeds": [0.5, 2]},
        {"seeds": [False, 2]},
    ],
)
def test_bad_specs_are_422(eval_client, h, body):
    r = eval_client.post("/v1/evaluations", json=body)
    assert r.status_code == 422, r.text
    h.problem_of(r)


def test_disabled_engine_is_503(client, h):
    r = client.post("/v1/evaluations", json={"seeds": [0, 1]})
    assert r.status_code == 503
    assert "not available" in h.problem_of(r)["detail"]
