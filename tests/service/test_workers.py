"""The bounded worker pool: capacity, outer deadline, one object per worker thread."""

from __future__ import annotations

import asyncio
import threading

import pytest

from service.errors import OverloadedError
from service.workers import JobTimeout, WorkerPool


def test_capacity_deadline_and_release():
    async def scenario() -> None:
        pool = WorkerPool(workers=1, queue_limit=1)
        gate = threading.Event()
        first = asyncio.ensure_future(pool.run(gate.wait, 5.0))
        second = asyncio.ensure_future(pool.run(lambda: 7))
        await asyncio.sleep(0.05)
        assert pool.in_flight == 2
        with pytest.raises(OverloadedError, match="capacity 2"):
            await pool.run(lambda: 1)
        gate.set()
        assert await first is True
        assert await second == 7
        assert pool.in_flight == 0

        release = threading.Event()
        with pytest.raises(JobTimeout):
            await pool.run(release.wait, 5.0, timeout_s=0.05)
        assert pool.timeouts == 1
        assert pool.in_flight == 1  # the abandoned job still holds its worker
        release.set()
        for _ in range(100):
            if pool.in_flight == 0:
                break
            await asyncio.sleep(0.01)
        assert pool.in_flight == 0
        pool.shutdown()
        with pytest.raises(OverloadedError):
            await pool.run(lambda: 1)

    asyncio.run(scenario())


def test_exceptions_propagate():
    async def scenario() -> None:
        pool = WorkerPool(workers=1, queue_limit=0)

        def bad() -> None:
            raise ValueError("from the job")

        with pytest.raises(ValueError, match="from the job"):
            await pool.run(bad)
        assert pool.in_flight == 0
        pool.shutdown()

    asyncio.run(scenario())


def test_thread_local_objects_are_per_thread_and_cached():
    pool = WorkerPool(workers=3, queue_limit=0)
    built: list[int] = []
    seen: dict[int, object] = {}
    lock = threading.Lock()

    def job() -> None:
        obj = pool.thread_local("solver", lambda: object())
        again = pool.thread_local("solver", lambda: object())
        assert obj is again
        with lock:
            built.append(threading.get_ident())
            seen[threading.get_ident()] = obj

    pool.run_on_every_thread(job)
    assert len(set(built)) == 3
    assert len({id(o) for o in seen.values()}) == 3
    pool.shutdown()


def test_overloaded_service_answers_503(make_client, h):
    client = make_client(workers=1, queue_limit=0)
    pool = client.app.state.pool
    gate = threading.Event()
    pool._executor.submit(gate.wait, 5.0)  # occupy the only thread outside the accounting
    with pool._lock:
        pool._in_flight += 1
    try:
        r = client.post("/v1/refine", json={"waypoints": [[0, 0], [1, 0]], "start": [0, 0, 0]})
        assert r.status_code == 503
        assert h.problem_of(r)["type"].endswith("overloaded")
        assert client.get("/readyz").status_code == 503
        assert client.get("/healthz").status_code == 200
    finally:
        with pool._lock:
            pool._in_flight -= 1
        gate.set()
