"""The job store on its own: leases, retries, exactly-once results, cancel, bad files."""

from __future__ import annotations

import sqlite3
import time

import pytest

from twin.batch import JobConflict, JobNotFound, JobSpec, StoreError
from twin.batch.spec import expand
from twin.batch.store import JobStore

FAKE = "twin.batch.testing:fake_rollout"


def _job(store, job_id="j1", n=3, **kw):
    spec = JobSpec(seeds=(0, n), particles=(10, 10), job_id=job_id, task=FAKE, **kw)
    return store.create_job(job_id, spec, expand(spec))


def test_store_uses_wal_and_survives_reopening(store_path):
    store = JobStore(store_path)
    _job(store)
    mode = sqlite3.connect(store_path).execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"
    again = JobStore(store_path)
    assert again.job_ids() == ["j1"]
    assert again.counts("j1")["queued"] == 3


def test_create_is_idempotent_and_conflicts_on_a_different_spec(store_path):
    store = JobStore(store_path)
    assert _job(store) == ("j1", True)
    assert _job(store) == ("j1", False)
    assert store.counts("j1")["queued"] == 3  # no duplicate tasks
    with pytest.raises(JobConflict, match="j1"):
        _job(store, n=4)


def test_claim_then_complete_writes_exactly_once(store_path):
    store = JobStore(store_path)
    _job(store, n=1)
    c = store.claim("w1", lease_s=30, max_attempts=3)
    assert c is not None and c.attempt == 1 and c.fn == FAKE
    assert store.claim("w2", lease_s=30, max_attempts=3) is None  # leased, not expired
    assert store.complete("j1", c.task.task_id, {"x": 1}, c.attempt) is True
    assert store.complete("j1", c.task.task_id, {"x": 2}, c.attempt) is False
    assert store.result_rows("j1") == [{"x": 1}]
    assert store.counts("j1")["done"] == 1
    assert store.job_row("j1")["finished"] is not None


def test_an_expired_lease_is_claimed_again_and_heartbeats_keep_it(store_path):
    store = JobStore(store_path)
    _job(store, n=1)
    c1 = store.claim("w1", lease_s=0.3, max_attempts=3)
    time.sleep(0.2)
    assert store.heartbeat("w1", "j1", c1.task.task_id, lease_s=0.3)
    time.sleep(0.2)
    assert store.claim("w2", lease_s=0.3, max_attempts=3) is None  # renewed
    time.sleep(0.4)
    c2 = store.claim("w2", lease_s=30, max_attempts=3)
    assert c2 is not None and c2.task.task_id == c1.task.task_id and c2.attempt == 2
    assert not store.heartbeat("w1", "j1", c1.task.task_id, lease_s=30)  # w1 lost it
    assert store.fail("w1", "j1", c1.task.task_id, "late", 3) is None


def test_failures_retry_until_the_attempt_limit(store_path):
    store = JobStore(store_path)
    _job(store, n=1)
    states = []
    for _ in range(3):
        c = store.claim("w", lease_s=30, max_attempts=3)
        states.append(store.fail("w", "j1", c.task.task_id, f"boom {c.attempt}", 3))
    assert states == ["queued", "queued", "failed"]
    assert store.claim("w", lease_s=30, max_attempts=3) is None
    (failure,) = store.failures("j1")
    assert failure["attempts"] == 3 and failure["error"] == "boom 3"
    assert store.metrics()["rollouts_failed"] == 1
    assert store.metrics()["rollouts_retried"] == 2


def test_a_lease_lost_on_the_last_attempt_fails_the_task(store_path):
    store = JobStore(store_path)
    _job(store, n=1)
    for _ in range(2):
        store.claim("w", lease_s=0.05, max_attempts=2)
        time.sleep(0.1)
    assert store.claim("w", lease_s=0.05, max_attempts=2) is None
    (failure,) = store.failures("j1")
    assert "lease expired" in failure["error"]


def test_cancel_keeps_results_and_stops_claims(store_path):
    store = JobStore(store_path)
    _job(store, n=3)
    c = store.claim("w", lease_s=30, max_attempts=3)
    store.complete("j1", c.task.task_id, {"ok": True}, 1)
    store.cancel("j1")
    assert store.claim("w", lease_s=30, max_attempts=3) is None
    counts = store.counts("j1")
    assert counts["done"] == 1 and counts["cancelled"] == 2
    with pytest.raises(JobNotFound, match="nope"):
        store.cancel("nope")


def test_unknown_job_and_corrupt_file_raise_specific_errors(tmp_path):
    store = JobStore(tmp_path / "ok.sqlite")
    with pytest.raises(JobNotFound, match="'missing'"):
        store.job_row("missing")
    bad = tmp_path / "bad.sqlite"
    bad.write_bytes(b"this is not a database" * 100)
    with pytest.raises(StoreError, match="cannot open job store"):
        JobStore(bad)
