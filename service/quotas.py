"""Per-client cap on queued evaluation rollouts (429 with ``Retry-After`` past it).

A client is named by its network address (one API key may be shared by every client of a
cell). The service remembers which jobs each client submitted, in memory; a job's
outstanding rollouts (neither done nor failed) are read from the engine's store on every
check, so finished and cancelled work frees the quota at once. After a restart the
service forgets whose jobs were whose and every client starts with an empty quota.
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
        self._jobs: dict[str, dict[str, str | None]] = {}
        self._lock = threading.Lock()

    def outstanding(self, client: str, engine: Any) -> tuple[int, list[float]]:
        """The client's outstanding rollouts and the ETAs (s) of its unfinished jobs.

        Forgets jobs that finished or that the store no longer knows.
        """
        jobs = self._jobs.get(client, {})
        total, etas = 0, []
        for job_id in list(jobs):
            try:
                st = engine.status(job_id, with_results=False)
            except Exception:  # noqa: BLE001 - a job the store lost holds no work
                jobs.pop(job_id)
                continue
            if st.status in TERMINAL:
                jobs.pop(job_id)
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
            jobs = self._jobs.setdefault(client, {})
            retry = idempotency_key is not None and idempotency_key in jobs.values()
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
            jobs[job_id_of(result)] = idempotency_key
            return result
