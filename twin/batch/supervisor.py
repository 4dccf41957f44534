"""A pool of local worker processes kept at full strength: dead workers are replaced.

Unlike ``concurrent.futures.ProcessPoolExecutor``, whose whole pool breaks when one worker
dies (``BrokenProcessPool``), the workers here share nothing but the job store: a dead worker
costs only its current lease, and :meth:`WorkerPool.check` starts a replacement.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import uuid
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import Any

from twin.batch.errors import InvalidJobSpec
from twin.batch.worker import WorkerSettings, worker_main

log = logging.getLogger(__name__)


def default_workers() -> int:
    """One worker per core available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


class WorkerPool:
    """``n`` worker processes (``spawn`` start method) claiming from one store.

    Args:
        store_path: job store file.
        n: number of workers (>= 1).
        settings: lease/poll settings handed to every worker.
        job_id: restrict the workers to one job (None: any job).
        start_method: ``spawn`` (default) or ``forkserver``; ``fork`` is refused.
    """

    def __init__(
        self,
        store_path: str | Path,
        n: int,
        settings: WorkerSettings,
        job_id: str | None = None,
        start_method: str = "spawn",
    ) -> None:
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 256:
            raise InvalidJobSpec(f"workers must be an integer 1..256, got {n!r}")
        if start_method not in ("spawn", "forkserver"):
            raise InvalidJobSpec(f"start_method must be spawn or forkserver, got {start_method!r}")
        self._ctx: Any = multiprocessing.get_context(start_method)
        self._store_path = str(store_path)
        self._settings = settings
        self._job_id = job_id
        self._stop = self._ctx.Event()
        self._procs: list[BaseProcess | None] = [None] * n
        self.restarts = 0
        self._token = uuid.uuid4().hex[:8]

    @property
    def size(self) -> int:
        return len(self._procs)

    def pids(self) -> list[int]:
        """Process ids of the live workers."""
        return [p.pid for p in self._procs if p is not None and p.is_alive() and p.pid]

    def _spawn(self, slot: int) -> BaseProcess:
        owner = f"{os.uname().nodename}:{os.getpid()}:{self._token}:w{slot}:{self.restarts}"
        proc = self._ctx.Process(
            target=worker_main,
            args=(self._store_path, owner, self._settings, self._stop, self._job_id),
            name=f"sheepdog-batch-w{slot}",
            daemon=True,
        )
        proc.start()
        return proc

    def start(self) -> None:
        """Start every worker."""
        self._stop.clear()
        for i in range(len(self._procs)):
            self._procs[i] = self._spawn(i)

    def check(self) -> int:
        """Replace workers that died; returns how many were restarted."""
        restarted = 0
        if self._stop.is_set():
            return 0
        for i, proc in enumerate(self._procs):
            if proc is not None and not proc.is_alive():
                log.warning(
                    "worker %s died (exit code %s); starting a new one", proc.name, proc.exitcode
                )
                proc.close()
                self.restarts += 1
                restarted += 1
                self._procs[i] = self._spawn(i)
        return restarted

    def stop(self, timeout_s: float = 10.0) -> None:
        """Ask the workers to stop after their current rollout; kill those still running after
        ``timeout_s`` (their leases expire and the tasks are claimed again later)."""
        self._stop.set()
        for proc in self._procs:
            if proc is not None:
                proc.join(timeout=timeout_s)
        for proc in self._procs:
            if proc is not None and proc.is_alive():
                log.warning("worker %s did not stop in %.1f s; killing it", proc.name, timeout_s)
                proc.kill()
                proc.join(timeout=5)
        self._procs = [None] * len(self._procs)
