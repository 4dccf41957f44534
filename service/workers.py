"""A bounded pool of worker threads for CPU-heavy work, with an outer deadline per job.

CasADi releases the GIL while solving, so threads give real parallelism for MPC solves;
but a CasADi solver object shared by concurrent calls crashes the process (NOTES.md), so
every worker thread builds and keeps its own solvers (:meth:`WorkerPool.thread_local`).
IPOPT's own wall-time option is not honoured promptly (0.33 s for a 0.05 s limit), hence
the outer deadline: :meth:`WorkerPool.run` stops waiting after ``timeout_s`` and raises
:class:`JobTimeout`; the abandoned job keeps its worker until it returns, and counts
against the queue limit until then, so overload still answers 503 rather than piling up.
"""

from __future__ import annotations

import asyncio
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, TypeVar

from service.errors import OverloadedError

T = TypeVar("T")

#: Solvers (or other per-thread objects) kept per worker thread, least recently used evicted.
THREAD_CACHE_SIZE = 8


class JobTimeout(Exception):  # noqa: N818 - reads better at call sites than JobTimeoutError
    """A job ran past its outer deadline (the worker may still be finishing it)."""


class WorkerPool:
    """Threads for CPU-heavy jobs; at most ``workers + queue_limit`` jobs in flight.

    Args:
        workers: number of threads.
        queue_limit: jobs allowed to wait for a free thread.
    """

    def __init__(self, workers: int, queue_limit: int) -> None:
        self.workers = workers
        self.capacity = workers + queue_limit
        self._executor = ThreadPoolExecutor(workers, thread_name_prefix="sheepdog-worker")
        self._local = threading.local()
        self._lock = threading.Lock()
        self._in_flight = 0
        self._running = 0
        self.timeouts = 0
        self.closed = False

    @property
    def in_flight(self) -> int:
        """Jobs submitted and not yet finished (running or queued, abandoned included)."""
        return self._in_flight

    @property
    def running(self) -> int:
        """Jobs currently executing on a worker thread."""
        return self._running

    def thread_local(self, key: Hashable, factory: Callable[[], T]) -> T:
        """The calling worker thread's own object for ``key``, built by ``factory`` once.

        Call from inside a job. Used for MPC solvers: one per worker thread and settings.
        """
        cache: OrderedDict[Hashable, Any] | None = getattr(self._local, "cache", None)
        if cache is None:
            cache = OrderedDict()
            self._local.cache = cache
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
        obj = factory()
        cache[key] = obj
        while len(cache) > THREAD_CACHE_SIZE:
            cache.popitem(last=False)
        return obj

    async def run(self, fn: Callable[..., T], *args: Any, timeout_s: float | None = None) -> T:
        """Run ``fn(*args)`` on a worker thread and await its result.

        Raises:
            OverloadedError: ``workers + queue_limit`` jobs are already in flight.
            JobTimeout: the job did not finish within ``timeout_s`` seconds.
            Exception: whatever ``fn`` raised.
        """
        with self._lock:
            if self.closed:
                raise OverloadedError("the worker pool is shutting down")
            if self._in_flight >= self.capacity:
                raise OverloadedError(
                    f"{self._in_flight} planning jobs are in flight (capacity {self.capacity}); "
                    "retry later"
                )
            self._in_flight += 1
        try:
            fut: Future[T] = self._executor.submit(self._call, fn, args)
        except RuntimeError:
            self._done(None)
            raise OverloadedError("the worker pool is shutting down") from None
        fut.add_done_callback(self._done)
        try:
            return await asyncio.wait_for(asyncio.wrap_future(fut), timeout_s)
        except TimeoutError:
            with self._lock:
                self.timeouts += 1
            raise JobTimeout(f"the job did not finish within {timeout_s} s") from None

    def _call(self, fn: Callable[..., T], args: tuple[Any, ...]) -> T:
        with self._lock:
            self._running += 1
        try:
            return fn(*args)
        finally:
            with self._lock:
                self._running -= 1

    def _done(self, _fut: object) -> None:
        with self._lock:
            self._in_flight -= 1

    def run_on_every_thread(self, fn: Callable[[], object], timeout_s: float = 120.0) -> None:
        """Run ``fn()`` once on each worker thread (e.g. to build its solvers), blocking.

        A barrier holds every job until all threads have one, so each thread runs exactly
        one. Call before serving, outside the event loop.

        Raises:
            Exception: whatever ``fn`` raised on any thread.
        """
        barrier = threading.Barrier(self.workers, timeout=timeout_s)

        def job() -> None:
            barrier.wait()
            fn()

        futures = [self._executor.submit(job) for _ in range(self.workers)]
        for fut in futures:
            fut.result(timeout=timeout_s)

    def shutdown(self) -> None:
        """Refuse new jobs, cancel queued ones; running ones finish in the background."""
        with self._lock:
            self.closed = True
        self._executor.shutdown(wait=False, cancel_futures=True)
