"""A watchdog thread: a stalled executor loop stops the arms.

The executor calls :meth:`Watchdog.kick` from its loop. The thread checks at a fixed rate:
while kicks are fresh it calls ``on_alive`` (used to kick the controller-side RTDE watchdog,
so a dead process also stops the arm); when none arrived for ``timeout_s`` it calls
``on_expire`` once (which trips the stop latch).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

log = logging.getLogger(__name__)


class Watchdog:
    """Monotonic-clock watchdog; use as a context manager.

    Args:
        timeout_s: longest allowed gap between kicks, seconds.
        on_expire: called once, from the watchdog thread, with a reason string.
        on_alive: called at every check while kicks are fresh (optional).
        period_s: check period, seconds (default: a tenth of the timeout, at most 0.1 s).
    """

    def __init__(
        self,
        timeout_s: float,
        on_expire: Callable[[str], None],
        on_alive: Callable[[], None] | None = None,
        period_s: float | None = None,
    ) -> None:
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        self.timeout_s = timeout_s
        self._on_expire = on_expire
        self._on_alive = on_alive
        self._period_s = period_s or min(0.1, timeout_s / 10)
        self._last = time.monotonic()
        self._budget_s = timeout_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.expired = False

    def kick(self) -> None:
        """Record that the loop is alive."""
        self._last = time.monotonic()

    @contextmanager
    def allow(self, seconds: float) -> Iterator[None]:
        """Allow one bounded blocking call (one with its own timeout) to take ``seconds``.

        The loop is still considered stalled if the call overruns ``seconds`` plus the normal
        timeout, so a call that ignores its own timeout still stops the arms.
        """
        self.kick()
        self._budget_s = self.timeout_s + seconds
        try:
            yield
        finally:
            self._budget_s = self.timeout_s
            self.kick()

    def extend(self, seconds: float) -> None:
        """Allow the gap until the next :meth:`restore` to take ``seconds`` more (in-process
        planning between two calls of the loop), kicking now."""
        self.kick()
        self._budget_s = self.timeout_s + seconds

    def restore(self) -> None:
        """End an :meth:`extend`, kicking now."""
        self._budget_s = self.timeout_s
        self.kick()

    def start(self) -> Watchdog:
        self.kick()
        self._thread = threading.Thread(target=self._run, name="sheepdog-watchdog", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)

    def __enter__(self) -> Watchdog:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            gap = time.monotonic() - self._last
            if gap > self._budget_s:
                if not self.expired:
                    self.expired = True
                    self._on_expire(f"watchdog: executor loop stalled for {gap:.2f} s")
            elif self._on_alive is not None and not self.expired:
                try:
                    self._on_alive()
                except Exception:
                    log.exception("watchdog on_alive callback failed")
