"""The evaluation engine: one facade over the job store and the local or Ray backend.

Used by ``sheepdog eval`` (blocking :meth:`EvaluationEngine.run` with a progress callback) and
by the HTTP service (``submit`` / ``status`` / ``cancel`` with background workers from
``start()``/``stop()``). All state is in the SQLite store, so an engine killed with -9 and
started again on the same file picks its jobs up where they were.
"""

from __future__ import annotations

import importlib.util
import logging
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from twin.batch.aggregate import aggregate
from twin.batch.errors import InvalidJobSpec, JobTimeout
from twin.batch.spec import JobSpec, expand
from twin.batch.store import JobInfo, JobStatus, JobStore
from twin.batch.supervisor import WorkerPool, default_workers
from twin.batch.worker import WorkerSettings

log = logging.getLogger(__name__)

BACKENDS = ("local", "ray")
TERMINAL = ("completed", "partial", "failed", "cancelled")


def derive_status(job: dict[str, Any], counts: dict[str, int]) -> str:
    """Job status from its task counts (see :class:`~twin.batch.store.JobStatus`)."""
    open_ = counts["queued"] + counts["leased"]
    if open_:
        started = job["started"] is not None or counts["done"] or counts["failed"]
        return "running" if started else "queued"
    if job["cancelled"]:
        return "cancelled"
    if counts["failed"] == 0:
        return "completed"
    return "failed" if counts["done"] == 0 else "partial"


class EvaluationEngine:
    """Batch evaluation of rollouts.

    Args:
        store_path: SQLite job store (created if missing).
        backend: ``local`` (worker processes on this machine) or ``ray``.
        workers: local worker processes (None: one per core). Ignored by Ray.
        lease_s: task lease; a dead worker's task is claimed again this long after its last
            heartbeat.
        heartbeat_s: lease renewal interval (None: ``lease_s / 4``).
        max_attempts: attempts per rollout before it is marked failed.
        poll_s: polling interval of workers and of :meth:`run`.
        task_timeout_s: longest one rollout may run before its attempt fails (None: no limit).
        ray_address: Ray cluster address (None: ``RAY_ADDRESS`` or a local instance).
        ray_num_cpus: CPUs of a local Ray instance (None: all).
        check_task: on submit, check that the task function's module can be found.
    """

    def __init__(
        self,
        store_path: str | Path,
        backend: str = "local",
        workers: int | None = None,
        *,
        lease_s: float = 30.0,
        heartbeat_s: float | None = None,
        max_attempts: int = 3,
        poll_s: float = 0.2,
        task_timeout_s: float | None = None,
        ray_address: str | None = None,
        ray_num_cpus: int | None = None,
        check_task: bool = True,
    ) -> None:
        if backend not in BACKENDS:
            raise InvalidJobSpec(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        if workers is not None and (
            isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256
        ):
            raise InvalidJobSpec(f"workers must be an integer 1..256, got {workers!r}")
        self.store = JobStore(store_path)
        self.backend = backend
        self.workers = workers or default_workers()
        self.settings = WorkerSettings(lease_s, heartbeat_s, max_attempts, poll_s, task_timeout_s)
        self._ray_address, self._ray_num_cpus = ray_address, ray_num_cpus
        self._check_task = check_task
        self._pool: WorkerPool | None = None
        self._thread: threading.Thread | None = None
        self._stopping = threading.Event()

    # ---- jobs -------------------------------------------------------------------------
    def submit(self, spec: JobSpec) -> JobInfo:
        """Store a job; the same ``job_id`` or ``idempotency_key`` returns the existing job.

        Raises:
            InvalidJobSpec: the task function's module cannot be found.
            JobConflict: the id or key is taken by a job with a different specification.
        """
        if not isinstance(spec, JobSpec):
            raise InvalidJobSpec(f"submit() needs a JobSpec, got {type(spec).__name__}")
        if self._check_task:
            module = (
                spec.task.partition(":")[0] if ":" in spec.task else spec.task.rpartition(".")[0]
            )
            try:
                found = importlib.util.find_spec(module) is not None
            except (ImportError, ValueError):
                found = False
            if not found:
                raise InvalidJobSpec(f"task module {module!r} of {spec.task!r} cannot be found")
        job_id = spec.job_id or uuid.uuid4().hex
        job_id, created = self.store.create_job(job_id, spec, expand(spec))
        if created:
            log.info("job %s: %d rollouts queued", job_id, spec.total)
        row = self.store.job_row(job_id)
        return JobInfo(job_id, derive_status(row, self.store.counts(job_id)), row["created"])

    def spec(self, job_id: str) -> JobSpec:
        """The job's specification. Raises :class:`~twin.batch.errors.JobNotFound`."""
        return JobSpec.from_dict(self.store.job_row(job_id)["spec"])

    def jobs(self) -> list[str]:
        """Every job id in the store, oldest first."""
        return self.store.job_ids()

    def status(self, job_id: str, with_results: bool = True) -> JobStatus:
        """Progress, rate, ETA and (when finished and ``with_results``) the results."""
        job = self.store.job_row(job_id)
        counts = self.store.counts(job_id)
        state = derive_status(job, counts)
        finished = counts["done"] + counts["failed"]
        rate = 0.0
        if job["started"] is not None and finished:
            end = job["finished"] if state in TERMINAL and job["finished"] else time.time()
            rate = finished / max(end - job["started"], 1e-6)
        remaining = counts["queued"] + counts["leased"]
        eta = remaining / rate if rate > 0 and remaining else (0.0 if state in TERMINAL else None)
        results = self.results(job_id) if with_results and state in TERMINAL else None
        return JobStatus(
            job_id,
            state,
            counts["done"],
            job["total"],
            counts["failed"],
            rate,
            eta,
            results,
            counts["leased"],
            counts["retried"],
            job["created"],
        )

    def results(self, job_id: str) -> dict[str, Any]:
        """``{"episodes": rows in task order, "aggregates": per strategy, "failures": [...]}``
        (whatever has finished so far)."""
        spec = self.spec(job_id)
        episodes = self.store.result_rows(job_id)
        failures = self.store.failures(job_id)
        single = len(spec.parameter_sets()) == 1
        return {
            "episodes": episodes,
            "aggregates": aggregate(episodes, failures, single),
            "failures": failures,
        }

    def cancel(self, job_id: str) -> JobStatus:
        """Cancel the job's unfinished rollouts (finished results are kept)."""
        self.store.cancel(job_id)
        return self.status(job_id)

    def metrics(self) -> dict[str, int]:
        """Store-wide counters: ``rollouts_done``, ``rollouts_failed``, ``rollouts_retried``,
        ``rollouts_running``, ``rollouts_queued``, ``jobs``."""
        return self.store.metrics()

    # ---- execution --------------------------------------------------------------------
    def _ray_runner(self) -> Any:
        from twin.batch.ray_backend import RayRunner

        return RayRunner(self.store, self.settings, self._ray_address, self._ray_num_cpus)

    def start(self) -> None:
        """Run every job in the background (service mode) until :meth:`stop`."""
        if self._thread is not None:
            return
        self._stopping.clear()
        if self.backend == "local":
            self._pool = WorkerPool(self.store.path, self.workers, self.settings)
            self._pool.start()
            target: Callable[[], None] = self._supervise
        else:
            runner = self._ray_runner()

            def target() -> None:
                runner.run(None, should_stop=self._stopping.is_set)

        self._thread = threading.Thread(target=target, name="batch-supervisor", daemon=True)
        self._thread.start()

    def _supervise(self) -> None:
        while not self._stopping.wait(0.5):
            if self._pool is not None:
                self._pool.check()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop background execution; running rollouts get ``timeout_s`` to finish."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s + 5)
            self._thread = None
        if self._pool is not None:
            self._pool.stop(timeout_s)
            self._pool = None

    def run(
        self,
        job_id: str,
        progress: Callable[[JobStatus], None] | None = None,
        timeout_s: float | None = None,
    ) -> JobStatus:
        """Block until the job is finished; ``progress(status)`` is called on every poll.

        Raises:
            JobTimeout: not finished after ``timeout_s`` (the job stays in the store).
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        self.store.job_row(job_id)  # JobNotFound early

        def tick() -> bool:
            st = self.status(job_id, with_results=False)
            if progress is not None:
                progress(st)
            if deadline is not None and time.monotonic() > deadline:
                raise JobTimeout(
                    f"job {job_id} not finished after {timeout_s} s ({st.done}/{st.total} done)"
                )
            return st.status in TERMINAL

        if self._thread is not None:  # background workers already run every job
            while not tick():
                time.sleep(self.settings.poll_s)
        elif self.backend == "ray":
            self._ray_runner().run(job_id, on_tick=tick)
        else:
            pool = WorkerPool(self.store.path, self.workers, self.settings, job_id=job_id)
            pool.start()
            try:
                while not tick():
                    pool.check()
                    time.sleep(self.settings.poll_s)
            finally:
                pool.stop()
        final = self.status(job_id)
        if progress is not None:
            progress(final)
        return final

    def __enter__(self) -> EvaluationEngine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
