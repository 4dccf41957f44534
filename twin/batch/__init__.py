"""Batch evaluation engine: durable SQLite jobs, local workers with expiring leases, Ray backend.

Public names (see ``docs/interfaces.md``): :class:`JobSpec`, :class:`EvaluationEngine`,
:class:`JobInfo`, :class:`JobStatus` and the errors in :mod:`twin.batch.errors`. Importing this
package does no work and does not import Ray.
"""

from twin.batch.engine import EvaluationEngine
from twin.batch.errors import (
    BackendUnavailable,
    BatchError,
    InvalidJobSpec,
    JobConflict,
    JobNotFound,
    StoreError,
)
from twin.batch.spec import JobSpec, TaskSpec
from twin.batch.store import JobInfo, JobStatus

__all__ = [
    "BackendUnavailable",
    "BatchError",
    "EvaluationEngine",
    "InvalidJobSpec",
    "JobConflict",
    "JobInfo",
    "JobNotFound",
    "JobSpec",
    "JobStatus",
    "StoreError",
    "TaskSpec",
]
