"""Run calls on a dedicated worker thread with our own deadline.

ur_rtde blocks for up to 60 s on connect and 300 s on a blocking move; a call that overruns
its deadline here raises DeadlineExceeded in the caller and marks the worker wedged, so no
further command is queued behind it (the controller-side RTDE watchdog then stops the arm).
All calls to one arm's RTDE interfaces go through one worker, so they never run concurrently.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, TypeVar

from clients.errors import DeadlineExceeded, RobotFault

T = TypeVar("T")


class CallWorker:
    """One daemon thread executing submitted callables in order.

    Args:
        name: used in thread names and error messages (e.g. ``"left"``).
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._q: queue.Queue[tuple[Callable[[], Any], Future[Any]] | None] = queue.Queue()
        self.wedged = False
        self._pending = 0
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name=f"rtde-{name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            fn, fut = item
            try:
                if not fut.set_running_or_notify_cancel():
                    continue
                try:
                    fut.set_result(fn())
                except BaseException as exc:  # handed to the caller
                    fut.set_exception(exc)
            finally:
                with self._lock:
                    self._pending -= 1

    def submit(self, fn: Callable[[], T]) -> Future[T]:
        """Queue ``fn``; raise RobotFault when the worker is wedged by an earlier overrun."""
        if self.wedged:
            raise RobotFault(f"{self.name} arm: an earlier call never returned; not sending more")
        fut: Future[T] = Future()
        with self._lock:
            self._pending += 1
        self._q.put((fn, fut))
        return fut

    @property
    def idle(self) -> bool:
        """True when no call is queued or running."""
        return self._pending == 0

    def wait(self, fut: Future[T], timeout_s: float, what: str) -> T:
        """Wait for a submitted call; on overrun mark wedged and raise DeadlineExceeded."""
        try:
            return fut.result(timeout=timeout_s)
        except TimeoutError:
            if not fut.cancel():
                self.wedged = True
            raise DeadlineExceeded(
                f"{self.name} arm: {what} did not finish within {timeout_s:.2f} s"
            ) from None

    def call(self, fn: Callable[[], T], timeout_s: float, what: str) -> T:
        """Run ``fn`` on the worker and return its result within ``timeout_s``."""
        return self.wait(self.submit(fn), timeout_s, what)

    def close(self) -> None:
        """Let the thread exit after the queued calls (a wedged thread is left as a daemon)."""
        self._q.put(None)
