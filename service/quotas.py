"""Per-client cap on queued evaluation rollouts (429 with ``Retry-After`` past it).

A client is named by its network address (one API key may be shared by every client of a
cell). Which client submitted which job is kept in the engine's job store
(:meth:`~twin.batch.store.JobStore.set_owner`), so a restarted service still counts the
jobs a client queued before; a job's outstanding rollouts (neither done nor failed) are read
from the store on every check, so finished and cancelled work frees the quota at once. The
check and the submit are serialised by a lock inside one service process; two processes
sharing one store can each admit a job at the same moment.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any, TypeVar

from service.errors import TooManyRequestsError

T = TypeVar("T")

#: Job states that hold no more queued work.
TERMINAL = frozenset({"completed", "partial", "failed", "cancelled"})
#: ``Retry-After`` is clamped to this range, seconds.
RETRY_AFTER_RANGE = (1, 3600)


class RolloutQuota:
    """How many rollouts each client has outstanding, and the cap on them.

    Args:
        limit: largest outstanding rollouts of one client.
        retry_after_s: ``Retry-After`` when none of the client's jobs has an ETA.
    """

    def __init__(self, limit: int, retry_after_s: int) -> None:
        self.limit = limit
        self.retry_after_s = retry_after_s
        self._lock = threading.Lock()

    def outstanding(self, client: str, engine: Any) -> tuple[int, list[float]]:
        """The client's outstanding rollouts and the ETAs (s) of its unfinished jobs."""
        total, etas = 0, []
        for job_id in engine.store.open_jobs_of(client):
            try:
                st = engine.status(job_id, with_results=False)
            except Exception:  # noqa: BLE001 - a job the store lost holds no work
                continue
            if st.status in TERMINAL:
                continue
            total += max(int(st.total) - int(st.done) - int(st.failed), 0)
            if st.eta_s is not None and math.isfinite(st.eta_s):
                etas.append(float(st.eta_s))
        return total, etas

    def submit(
        self,
        client: str,
        engine: Any,
        rollouts: int,
        idempotency_key: str | None,
        submit: Callable[[], T],
        job_id_of: Callable[[T], str],
    ) -> T:
        """Run ``submit()`` if the client's outstanding rollouts plus ``rollouts`` fit.

        A retry with an idempotency key the client already used is let through (the
        engine answers with the existing job, adding no work).

        Raises:
            TooManyRequestsError: the job does not fit now; ``Retry-After`` is the soonest
                ETA of the client's jobs (or ``retry_after_s``), clamped to 1..3600 s.
        """
        with self._lock:
            retry = idempotency_key is not None and engine.store.owns_key(client, idempotency_key)
            if not retry:
                queued, etas = self.outstanding(client, engine)
                if queued + rollouts > self.limit:
                    lo, hi = RETRY_AFTER_RANGE
                    wait = min(etas) if etas else float(self.retry_after_s)
                    raise TooManyRequestsError(
                        f"{queued} rollouts of yours are queued or running and this job adds "
                        f"{rollouts}; at most {self.limit} may be outstanding per client: "
                        "retry when some have finished",
                        retry_after_s=min(max(math.ceil(wait), lo), hi),
                    )
            result = submit()
            engine.store.set_owner(job_id_of(result), client)
            return result
