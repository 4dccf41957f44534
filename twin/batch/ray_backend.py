"""Ray backend: the same task function on a Ray cluster, results written once to the store.

The driver (the process calling :meth:`RayRunner.run`) leases tasks from the
:class:`~twin.batch.store.JobStore` exactly as a local worker does, sends each to Ray as a
task with ``max_retries=0``, renews the leases while they run and stores each outcome with
the same ``complete``/``fail`` calls, so retries, the 3-attempt limit and exactly-once results
are the store's, not Ray's. Ray is imported only when this backend runs (``pip install
'sheepdog[ray]'``).

Pointing it at a cluster: start one (``ray start --head`` on the head node, ``ray start
--address HEAD:6379`` on the others; every node needs this project installed, or pass
``runtime_env={"working_dir": "."}``), then give the address: ``EvaluationEngine(...,
backend="ray", ray_address="HEAD:6379")``, ``sheepdog eval --backend ray --ray-address
HEAD:6379``, or set ``RAY_ADDRESS``. Without an address a local Ray instance is started.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from typing import Any

from twin.batch.errors import BackendUnavailable
from twin.batch.store import ClaimedTask, JobStore
from twin.batch.worker import WorkerSettings, describe_error, load_task_function, run_task

log = logging.getLogger(__name__)


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise BackendUnavailable(
            "the Ray backend needs the 'ray' package: pip install 'sheepdog[ray]'"
        ) from exc
    return ray


def ray_rollout(claimed: ClaimedTask) -> tuple[str, Any]:
    """Body of the Ray task: ``("ok", row)`` or ``("error", description)``."""
    try:
        return "ok", run_task(load_task_function(claimed.fn), claimed)
    except Exception as exc:
        return "error", describe_error(exc)


class RayRunner:
    """Drives store tasks through Ray.

    Args:
        store: the job store.
        settings: lease/attempt settings (the driver renews every in-flight lease).
        address: Ray cluster address (None: ``RAY_ADDRESS`` or a new local instance).
        num_cpus: CPUs of a new local instance (None: all).
        runtime_env: Ray runtime environment (e.g. ``{"working_dir": "."}``).
    """

    def __init__(
        self,
        store: JobStore,
        settings: WorkerSettings,
        address: str | None = None,
        num_cpus: int | None = None,
        runtime_env: dict[str, Any] | None = None,
    ) -> None:
        self._ray = _import_ray()
        self._store, self._s = store, settings
        self._address = address or os.environ.get("RAY_ADDRESS")
        self._num_cpus, self._runtime_env = num_cpus, runtime_env
        self._owner = f"ray:{os.uname().nodename}:{os.getpid()}:{id(self):x}"
        self._remote: Any = None

    def _init(self) -> None:
        ray = self._ray
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {
                "include_dashboard": False,
                "log_to_driver": False,
                "ignore_reinit_error": True,
            }
            if self._address:
                kwargs["address"] = self._address
            elif self._num_cpus is not None:
                kwargs["num_cpus"] = self._num_cpus
            if self._runtime_env:
                kwargs["runtime_env"] = self._runtime_env
            try:
                ray.init(**kwargs)
            except Exception as exc:
                raise BackendUnavailable(f"cannot start or reach Ray ({kwargs}): {exc}") from exc
        if self._remote is None:
            self._remote = ray.remote(num_cpus=1, max_retries=0)(ray_rollout)

    def capacity(self) -> int:
        """Rollouts kept in flight: the cluster's CPU count."""
        return max(1, int(self._ray.cluster_resources().get("CPU", 1)))

    def run(
        self,
        job_id: str | None = None,
        should_stop: Callable[[], bool] = lambda: False,
        on_tick: Callable[[], None] = lambda: None,
    ) -> None:
        """Run until ``job_id``'s tasks are all finished (or, with no job id, until
        ``should_stop()``); ``on_tick`` is called about every ``poll_s``."""
        self._init()
        ray, s = self._ray, self._s
        inflight: dict[Any, ClaimedTask] = {}
        started: dict[Any, float] = {}
        last_beat = time.time()
        cap = self.capacity()
        while True:
            stopping = should_stop()
            while not stopping and len(inflight) < cap:
                claimed = self._store.claim(self._owner, s.lease_s, s.max_attempts, job_id)
                if claimed is None:
                    break
                ref = self._remote.remote(claimed)
                inflight[ref], started[ref] = claimed, time.monotonic()
            if not inflight:
                if stopping or (job_id is not None and self._job_open(job_id) == 0):
                    return
                on_tick()
                time.sleep(s.poll_s)
                continue
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=s.poll_s)
            for ref in ready:
                started.pop(ref, None)
                self._finish(ref, inflight.pop(ref))
            if s.task_timeout_s is not None:
                for ref in [
                    r for r, t0 in started.items() if time.monotonic() - t0 > s.task_timeout_s
                ]:
                    ray.cancel(ref, force=True)
                    c = inflight.pop(ref)
                    del started[ref]
                    msg = f"TimeoutError: rollout exceeded task_timeout_s={s.task_timeout_s} s"
                    self._store.fail(self._owner, c.job_id, c.task.task_id, msg, s.max_attempts)
            if time.time() - last_beat >= s.heartbeat_interval_s:
                last_beat = time.time()
                for c in inflight.values():
                    self._store.heartbeat(self._owner, c.job_id, c.task.task_id, s.lease_s)
            on_tick()

    def _job_open(self, job_id: str) -> int:
        counts = self._store.counts(job_id)
        return counts["queued"] + counts["leased"]

    def _finish(self, ref: Any, claimed: ClaimedTask) -> None:
        tid = claimed.task.task_id
        try:
            kind, value = self._ray.get(ref)
        except Exception as exc:  # the Ray worker died (WorkerCrashedError) or similar
            kind, value = "error", describe_error(exc)
        if kind == "ok":
            self._store.complete(claimed.job_id, tid, value, claimed.attempt)
        else:
            log.info("ray task %s attempt %d failed: %s", tid, claimed.attempt, value[:200])
            self._store.fail(self._owner, claimed.job_id, tid, value, self._s.max_attempts)
