"""Values the engine hands out: submitted jobs, job progress, leased tasks."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from twin.batch.spec import TaskSpec


@dataclass(frozen=True)
class JobInfo:
    """A submitted job. ``created``: seconds since the epoch."""

    id: str
    status: str
    created: float


@dataclass(frozen=True)
class JobStatus:
    """Progress and (once finished) results of a job.

    Attributes:
        id: job id.
        status: ``queued``, ``running``, ``completed``, ``partial``, ``failed`` or ``cancelled``.
        done: rollouts with a result.
        total: rollouts in the job.
        failed: rollouts that failed for good (after the last attempt).
        rollouts_per_s: finished rollouts per second of wall time since the first claim.
        eta_s: estimated seconds to finish, or None when unknown or finished.
        results: ``{"episodes", "aggregates", "failures"}`` once the job is finished, else None.
        running: rollouts currently leased by a worker.
        retried: extra attempts spent on retries (over all tasks).
        created: submission time, seconds since the epoch.
    """

    id: str
    status: str
    done: int
    total: int
    failed: int
    rollouts_per_s: float
    eta_s: float | None
    results: dict[str, Any] | None
    running: int = 0
    retried: int = 0
    created: float = 0.0


@dataclass(frozen=True)
class ClaimedTask:
    """A task leased to one owner: what a worker needs to run it."""

    job_id: str
    task: TaskSpec
    attempt: int
    fn: str
