"""Errors of the language-model backends (all caught by the planners, which then fall back)."""

from __future__ import annotations

from planner.errors import PlannerError


class BackendError(PlannerError):
    """A language-model backend failed: transport, HTTP status, or a reply we cannot use."""


class BackendTimeoutError(BackendError):
    """The endpoint did not answer within the configured timeout."""


class InvalidReplyError(BackendError):
    """The reply is not valid JSON, breaks the schema, is oversized or violates preconditions."""


class NoRecordedReplyError(BackendError):
    """Replay mode found no recorded response for this request."""
