"""The batch engine's exception hierarchy; every input check in ``twin.batch`` raises one."""

from __future__ import annotations

from twin.errors import TwinError


class BatchError(Exception):
    """Base class of every error the batch evaluation engine raises."""


class InvalidJobSpec(BatchError, TwinError):  # noqa: N818 (domain names, as planner.errors)
    """A job specification has a bad field (range, type, unknown name, bad dotted path).

    Also a :class:`twin.errors.TwinError` (hence a ``ValueError``), like the twin's input checks.
    """


class JobNotFound(BatchError, KeyError):  # noqa: N818 (domain names, as planner.errors)
    """No job with the given id exists in the store."""

    def __str__(self) -> str:  # KeyError quotes its argument; keep the message readable
        return str(self.args[0]) if self.args else "job not found"


class JobConflict(BatchError):  # noqa: N818 (domain names, as planner.errors)
    """A job id or idempotency key is already used by a job with a different specification."""


class BackendUnavailable(BatchError, RuntimeError):  # noqa: N818 (domain names, as planner.errors)
    """The requested execution backend (e.g. Ray) is not installed or cannot start."""


class StoreError(BatchError, RuntimeError):
    """The job store file cannot be opened or has an incompatible schema."""


class JobTimeout(BatchError, TimeoutError):  # noqa: N818 (domain names, as planner.errors)
    """A blocking :meth:`EvaluationEngine.run` did not finish within its ``timeout_s``."""
