"""Local worker processes: claim a task, run the rollout under a renewed lease, store the row.

A worker is a plain process (started with the ``spawn`` method: PyBullet and threads do not
survive ``fork``). It claims one task at a time from the :class:`~twin.batch.store.JobStore`,
a heartbeat thread keeps its lease alive while the rollout runs, and the result is written in
one transaction. If the process dies (segfault, OOM kill, SIGKILL) the lease simply expires
and another worker claims the task again; a rollout that raises is retried until it has used
``max_attempts`` attempts, then marked ``failed`` with its error.
"""

from __future__ import annotations

import importlib
import logging
import math
import multiprocessing
import os
import threading
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.batch.errors import InvalidJobSpec
from twin.batch.store import ClaimedTask, JobStore

log = logging.getLogger(__name__)

TaskFunction = Callable[[int, str, int, dict], Mapping[str, Any]]


@dataclass(frozen=True)
class WorkerSettings:
    """How workers lease and poll.

    Attributes:
        lease_s: lease length; a task whose worker stops renewing is claimable again after it.
        heartbeat_s: interval of lease renewals (default: a quarter of the lease).
        max_attempts: attempts per task before it is marked failed.
        poll_s: sleep between claims when no task is ready.
        task_timeout_s: longest a rollout may run (None: no limit). A local worker past it
            records the failed attempt and ends its own process (the supervisor starts a new
            one); the Ray backend cancels the Ray task.
    """

    lease_s: float = 30.0
    heartbeat_s: float | None = None
    max_attempts: int = 3
    poll_s: float = 0.2
    task_timeout_s: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lease_s) and self.lease_s > 0):
            raise InvalidJobSpec(f"lease_s must be > 0, got {self.lease_s}")
        hb = self.heartbeat_s
        if hb is not None and not (math.isfinite(hb) and 0 < hb < self.lease_s):
            raise InvalidJobSpec(f"heartbeat_s must be in (0, lease_s), got {hb}")
        if not 1 <= self.max_attempts <= 100:
            raise InvalidJobSpec(f"max_attempts must be 1..100, got {self.max_attempts}")
        if not (math.isfinite(self.poll_s) and 0 < self.poll_s <= 60):
            raise InvalidJobSpec(f"poll_s must be in (0, 60], got {self.poll_s}")
        to = self.task_timeout_s
        if to is not None and not (math.isfinite(to) and to > 0):
            raise InvalidJobSpec(f"task_timeout_s must be > 0 or None, got {to}")

    @property
    def heartbeat_interval_s(self) -> float:
        return self.heartbeat_s if self.heartbeat_s is not None else self.lease_s / 4


def load_task_function(path: str) -> TaskFunction:
    """Import ``package.module:function`` (or ``package.module.function``).

    Raises:
        InvalidJobSpec: the module or function cannot be imported or is not callable.
    """
    module_name, sep, attr = path.partition(":")
    if not sep:
        module_name, _, attr = path.rpartition(".")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise InvalidJobSpec(f"task module {module_name!r} cannot be imported: {exc}") from exc
    fn = getattr(module, attr, None)
    if not callable(fn):
        raise InvalidJobSpec(f"task {path!r}: {module_name} has no callable {attr!r}")
    return fn


def to_jsonable(value: Any) -> Any:
    """Plain JSON value of a row: numpy to Python, tuples to lists, NaN/inf to None."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(f"row value of type {type(value).__name__} is not JSON-serialisable")


def run_task(fn: TaskFunction, claimed: ClaimedTask) -> dict[str, Any]:
    """Call the task function and return its JSON-able row (plus ``task_id`` and ``params``)."""
    t = claimed.task
    row = fn(t.seed, t.strategy, t.particles, dict(t.params))
    if not isinstance(row, Mapping):
        raise TypeError(f"task function returned {type(row).__name__}, expected a dict row")
    out = to_jsonable(row)
    out.setdefault("seed", t.seed)
    out.setdefault("strategy", t.strategy)
    out["task_id"] = t.task_id
    out["params"] = to_jsonable(t.params)
    return out


def describe_error(exc: BaseException) -> str:
    """``Type: message`` plus the innermost traceback lines (at most ~2 kB)."""
    tb = "".join(traceback.format_exception(exc)[-4:])
    return f"{type(exc).__name__}: {exc}\n{tb}"[-2000:]


class _Heartbeat(threading.Thread):
    """Renews one lease every ``interval_s`` until stopped."""

    def __init__(self, store: JobStore, owner: str, claimed: ClaimedTask, s: WorkerSettings):
        super().__init__(daemon=True, name=f"heartbeat-{claimed.task.task_id}")
        self._store, self._owner, self._claimed, self._s = store, owner, claimed, s
        self._stop_evt = threading.Event()
        self.lost = False

    def run(self) -> None:
        c, s = self._claimed, self._s
        timeout = s.task_timeout_s
        deadline = None if timeout is None else time.monotonic() + timeout
        interval = (
            s.heartbeat_interval_s if timeout is None else min(s.heartbeat_interval_s, timeout / 4)
        )
        while not self._stop_evt.wait(interval):
            if deadline is not None and time.monotonic() > deadline:
                msg = f"TimeoutError: rollout exceeded task_timeout_s={s.task_timeout_s} s"
                log.error("task %s: %s; ending worker %d", c.task.task_id, msg, os.getpid())
                self._store.fail(self._owner, c.job_id, c.task.task_id, msg, s.max_attempts)
                os._exit(75)  # the rollout cannot be interrupted in-process; the pool restarts us
            try:
                if not self._store.heartbeat(
                    self._owner, c.job_id, c.task.task_id, self._s.lease_s
                ):
                    self.lost = True  # cancelled or taken over; the rollout's row is discarded
                    return
            except Exception as exc:  # a locked or vanished store must not kill the rollout
                log.warning("heartbeat for %s failed: %s", c.task.task_id, exc)

    def stop(self) -> None:
        self._stop_evt.set()
        self.join(timeout=5)


def process_one(
    store: JobStore,
    owner: str,
    settings: WorkerSettings,
    claimed: ClaimedTask,
    cache: dict[str, TaskFunction],
) -> str:
    """Run one claimed task to its stored outcome: ``done``, ``queued`` (retry) or ``failed``."""
    hb = _Heartbeat(store, owner, claimed, settings)
    hb.start()
    try:
        fn = cache.get(claimed.fn)
        if fn is None:
            fn = cache[claimed.fn] = load_task_function(claimed.fn)
        row = run_task(fn, claimed)
    except Exception as exc:
        hb.stop()
        log.info("task %s attempt %d failed: %s", claimed.task.task_id, claimed.attempt, exc)
        state = store.fail(
            owner, claimed.job_id, claimed.task.task_id, describe_error(exc), settings.max_attempts
        )
        return state or "lost"
    hb.stop()
    return (
        "done"
        if store.complete(claimed.job_id, claimed.task.task_id, row, claimed.attempt)
        else "discarded"
    )


def worker_main(
    store_path: str,
    owner: str,
    settings: WorkerSettings,
    stop: Any = None,
    job_id: str | None = None,
) -> None:
    """Entry point of a worker process: claim and run tasks until ``stop`` is set.

    Args:
        store_path: job store file.
        owner: unique lease-owner name of this worker.
        settings: lease and poll settings.
        stop: a ``multiprocessing.Event``; also stops when the parent process has died.
        job_id: only claim tasks of this job (None: any job).
    """
    store = JobStore(store_path)
    parent = multiprocessing.parent_process()
    cache: dict[str, TaskFunction] = {}
    log.debug("worker %s (pid %d) started", owner, os.getpid())
    while not (stop is not None and stop.is_set()):
        if parent is not None and not parent.is_alive():
            log.warning("worker %s: parent died, exiting", owner)
            return
        claimed = store.claim(owner, settings.lease_s, settings.max_attempts, job_id)
        if claimed is None:
            time.sleep(settings.poll_s)
            continue
        process_one(store, owner, settings, claimed, cache)
