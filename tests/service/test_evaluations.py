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
        json={"seeds": [0, 3], "strategies": ["herd", "direct"], "particles": [80, 90]},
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
    assert all(80 <= e["particles_total"] <= 90 for e in episodes)
    assert set(body["results"]["aggregates"]) == {"herd", "direct"}


def test_idempotency_key_returns_the_same_job(eval_client):
    body = {"seeds": [0, 1], "idempotency_key": "abc"}
    a = eval_client.post("/v1/evaluations", json=body).json()
    b = eval_client.post("/v1/evaluations", json=body).json()
    assert a["id"] == b["id"]
    r = eval_client.post("/v1/evaluations", json={"seeds": [0, 2], "idempotency_key": "abc"})
    assert r.status_code == 409


def test_cancel_and_unknown_ids(eval_client, h):
    r = eval_client.post("/v1/evaluations", json={"seeds": [0, 400], "particles": [80, 80]})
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


# ---- validated at the door (issue 20): bounds from planner.workspace.PARTICLE_RANGE


def _bounds():
    from planner.workspace import PARTICLE_RANGE

    return PARTICLE_RANGE


@pytest.mark.parametrize(
    "particles",
    [
        lambda lo, hi: [hi + 1, hi + 1],  # the issue's [2000, 2000] when the range ends at 500
        lambda lo, hi: [lo - 1, lo],
        lambda lo, hi: [lo, hi + 1],
        lambda lo, hi: [0, 0],
    ],
)
def test_particle_counts_outside_the_twins_range_are_422_at_the_door(eval_client, h, particles):
    lo, hi = _bounds()
    r = eval_client.post("/v1/evaluations", json={"seeds": [0, 1], "particles": particles(lo, hi)})
    assert r.status_code == 422, r.text
    problem = h.problem_of(r)
    assert problem["errors"][0]["loc"][:2] == ["body", "particles"]


def test_the_issues_2000_particles_request_is_422(eval_client, h):
    r = eval_client.post("/v1/evaluations", json={"seeds": [0, 1], "particles": [2000, 2000]})
    assert r.status_code == 422, r.text
    assert "particles" in h.problem_of(r)["detail"]


def test_the_particle_range_ends_are_accepted(eval_client):
    lo, hi = _bounds()
    for pair in ([lo, lo], [hi, hi], [lo, hi]):
        r = eval_client.post("/v1/evaluations", json={"seeds": [0, 1], "particles": pair})
        assert r.status_code == 202, (pair, r.text)


def test_schema_publishes_the_particle_range(eval_client):
    lo, hi = _bounds()
    doc = eval_client.get("/openapi.json").json()
    prop = doc["components"]["schemas"]["EvaluationRequest"]["properties"]["particles"]
    for item in prop["prefixItems"]:
        assert (item["minimum"], item["maximum"]) == (lo, hi)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"seeds": [3, 3]}, "seeds"),
        ({"seeds": [5, 2]}, "seeds"),
        ({"seeds": [-1, 2]}, "seeds"),
        ({"seeds": [0, 2**31 + 1]}, "seeds"),
        ({"seeds": [0, 2], "strategies": ["herd", "herd"]}, "strategies"),
        ({"seeds": [0, 2], "strategies": ["sheep"]}, "strategies"),
        ({"seeds": [0, 2], "particles": [140, 100]}, "particles"),
    ],
)
def test_seeds_and_strategies_are_validated_at_the_door(make_client, h, body, field):
    # no engine: a request the door lets through would answer 503, not 422
    client = make_client(evaluations=False)
    r = client.post("/v1/evaluations", json=body)
    assert r.status_code == 422, r.text
    assert h.problem_of(r)["errors"][0]["loc"][:2] == ["body", field]


def test_integral_floats_count_as_integers(eval_client):
    r = eval_client.post("/v1/evaluations", json={"seeds": [0.0, 2.0], "particles": [140.0, 140]})
    assert r.status_code == 202, r.text


def test_job_size_is_capped(make_client, tmp_path, h):
    client = make_client(
        evaluations=True,
        evaluations_db=str(tmp_path / "jobs.sqlite"),
        evaluation_workers=1,
        evaluation_task=FAKE,
        max_rollouts_per_job=10,
    )
    r = client.post("/v1/evaluations", json={"seeds": [0, 5], "strategies": ["herd", "direct"]})
    assert r.status_code == 202, r.text
    r = client.post("/v1/evaluations", json={"seeds": [0, 11]})
    assert r.status_code == 422
    assert "11 rollouts" in h.problem_of(r)["detail"]
    r = client.post(
        "/v1/evaluations", json={"seeds": [0, 4], "strategies": ["herd", "direct", "landmark"]}
    )
    assert r.status_code == 422
    assert "12 rollouts" in h.problem_of(r)["detail"]


def test_each_clients_queued_rollouts_are_capped_with_retry_after(make_client, tmp_path, h):
    client = make_client(
        evaluations=True,
        evaluations_db=str(tmp_path / "jobs.sqlite"),
        evaluation_workers=1,
        evaluation_task=FAKE,
        max_queued_rollouts_per_client=500,
        retry_after_s=7,
    )
    first = client.post("/v1/evaluations", json={"seeds": [0, 400], "particles": [140, 140]})
    assert first.status_code == 202, first.text
    r = client.post("/v1/evaluations", json={"seeds": [0, 400], "particles": [141, 141]})
    assert r.status_code == 429, r.text
    retry = int(r.headers["Retry-After"])
    assert 1 <= retry <= 3600
    assert "at most 500" in h.problem_of(r)["detail"]
    # the same request again (its idempotency key) is not new work
    key = {"seeds": [0, 100], "idempotency_key": "k1"}
    assert client.post("/v1/evaluations", json=key).status_code in (202, 429)
    # cancelling the first job frees the quota at once
    client.delete(f"/v1/evaluations/{first.json()['id']}")
    r = client.post("/v1/evaluations", json={"seeds": [0, 400], "particles": [141, 141]})
    assert r.status_code == 202, r.text


def test_a_restarted_service_still_counts_the_clients_queued_rollouts(make_client, tmp_path, h):
    settings = dict(
        evaluations=True,
        evaluations_db=str(tmp_path / "jobs.sqlite"),
        evaluation_workers=1,
        evaluation_task="twin.batch.testing:sleepy_rollout",  # 0.3 s each: the job stays queued
        max_queued_rollouts_per_client=500,
    )
    first = make_client(**settings)
    r = first.post("/v1/evaluations", json={"seeds": [0, 400], "idempotency_key": "k1"})
    assert r.status_code == 202, r.text
    job = r.json()["id"]
    again = make_client(**settings)  # a new app (and quota) on the same store
    r = again.post("/v1/evaluations", json={"seeds": [0, 400], "particles": [141, 141]})
    assert r.status_code == 429, r.text
    assert "at most 500" in h.problem_of(r)["detail"]
    # its earlier idempotency key is still known as the client's: the same job, no 429
    r = again.post("/v1/evaluations", json={"seeds": [0, 400], "idempotency_key": "k1"})
    assert r.status_code == 202 and r.json()["id"] == job, r.text


def test_store_keeps_each_jobs_first_owner_and_forgets_finished_jobs(tmp_path):
    from twin.batch.spec import JobSpec, expand
    from twin.batch.store import JobStore

    store = JobStore(tmp_path / "jobs.sqlite")
    specs = [JobSpec(seeds=(0, 2), idempotency_key=k, task=FAKE) for k in ("a", "b")]
    for i, spec in enumerate(specs):
        store.create_job(f"j{i}", spec, expand(spec))
    store.set_owner("j0", "10.0.0.1")
    store.set_owner("j0", "10.0.0.2")  # a second claim does not take the job over
    store.set_owner("j1", "10.0.0.2")
    assert store.open_jobs_of("10.0.0.1") == ["j0"]
    assert store.open_jobs_of("10.0.0.2") == ["j1"]
    assert store.owns_key("10.0.0.1", "a") and not store.owns_key("10.0.0.1", "b")
    store.cancel("j0")
    assert store.open_jobs_of("10.0.0.1") == []
    assert store.owns_key("10.0.0.1", "a")  # a finished job's key still names its owner


def test_quota_retry_after_comes_from_the_soonest_eta():
    from types import SimpleNamespace

    from service.errors import TooManyRequestsError
    from service.quotas import RolloutQuota

    class Owners:  # the store's owner ledger, kept in a dict
        def __init__(self):
            self.owner = {}

        def set_owner(self, job_id, client):
            self.owner.setdefault(job_id, client)

        def open_jobs_of(self, client):
            return [j for j, c in self.owner.items() if c == client]

        def owns_key(self, client, key):
            return False

    class Engine:
        def __init__(self):
            self.jobs = {}
            self.store = Owners()

        def submit(self, total, eta):
            job_id = f"j{len(self.jobs)}"
            self.jobs[job_id] = SimpleNamespace(
                status="running", total=total, done=0, failed=0, eta_s=eta
            )
            return SimpleNamespace(id=job_id)

        def status(self, job_id, with_results=True):
            return self.jobs[job_id]

    engine, quota = Engine(), RolloutQuota(limit=100, retry_after_s=30)
    quota.submit("a", engine, 60, None, lambda: engine.submit(60, 12.2), lambda j: j.id)
    quota.submit("a", engine, 30, None, lambda: engine.submit(30, 40.0), lambda j: j.id)
    with pytest.raises(TooManyRequestsError) as err:
        quota.submit("a", engine, 20, None, lambda: engine.submit(20, 1.0), lambda j: j.id)
    assert err.value.retry_after_s == 13  # ceil of the soonest ETA, 12.2 s
    # another client has its own quota
    quota.submit("b", engine, 100, None, lambda: engine.submit(100, None), lambda j: j.id)
    # a finished job frees its rollouts; partly done jobs count what is left
    engine.jobs["j0"].status = "completed"
    engine.jobs["j1"].done = 25  # 5 of 30 left
    quota.submit("a", engine, 95, None, lambda: engine.submit(95, None), lambda j: j.id)
    with pytest.raises(TooManyRequestsError) as err:
        quota.submit("b", engine, 1, None, lambda: engine.submit(1, None), lambda j: j.id)
    assert err.value.retry_after_s == 30  # no ETA known: the configured default
