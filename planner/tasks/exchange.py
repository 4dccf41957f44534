"""One validated exchange with a model: ask (or replay), record, parse, retry.

Shared by the LLM task planner and the VLM check. ``ask_validated`` never raises a backend
failure: it returns ``(value, None)`` on success and ``(None, reason)`` after the last
failed attempt, so callers fall back explicitly. With a :class:`StepDeadline` each attempt's
timeout is cut to what is left of the step, and no attempt starts once it has run out (the
skipped request is recorded as a failure, so a replay repeats the fallback).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any, TypeVar

from planner.errors import PlannerError
from planner.tasks.chat import LLMSettings, complete
from planner.tasks.deadline import StepDeadline
from planner.tasks.errors import BackendError, BackendTimeoutError, NoRecordedReplyError
from planner.tasks.recorder import Recorder, request_key

log = logging.getLogger(__name__)

T = TypeVar("T")


def ask(
    settings: LLMSettings,
    recorder: Recorder,
    messages: list[dict[str, Any]],
    *,
    kind: str,
    prompt_version: str,
    deadline: StepDeadline | None = None,
) -> str:
    """One answer for ``messages``: from the replay file, or the endpoint (then recorded).

    Raises:
        BackendError: transport/HTTP failure, timeout (own or the step's), oversized reply,
            or nothing recorded.
    """
    key = request_key(messages)
    if recorder.mode == "replay":
        return recorder.replay(key, kind=kind, model=settings.model)
    note: dict[str, Any] = {
        "kind": kind,
        "model": settings.model,
        "prompt_version": prompt_version,
    }
    left = deadline.remaining() if deadline is not None else float("inf")
    if deadline is not None and deadline.expired:
        error = "the step deadline expired before the request"
        recorder.record(key, **note, error=error, messages=messages)
        raise BackendTimeoutError(error)
    if left < settings.timeout_s:
        settings = replace(settings, timeout_s=left)
    t0 = time.monotonic()
    try:
        content = complete(settings, messages)
    except BackendError as exc:
        latency = time.monotonic() - t0
        recorder.record(key, **note, error=str(exc), latency_s=latency, messages=messages)
        raise
    latency = time.monotonic() - t0
    recorder.record(key, **note, content=content, latency_s=latency, messages=messages)
    return content


def ask_validated(
    settings: LLMSettings,
    recorder: Recorder,
    messages: list[dict[str, Any]],
    parse: Callable[[str], T],
    *,
    kind: str,
    prompt_version: str,
    sleep: Callable[[float], None] = time.sleep,
    deadline: StepDeadline | None = None,
) -> tuple[T | None, str | None]:
    """Ask up to ``1 + settings.retries`` times until ``parse`` accepts a reply.

    Args:
        settings: endpoint settings (timeout, retries, backoff).
        recorder: record/replay of the raw replies.
        messages: chat messages.
        parse: reply content -> value; raises a ``PlannerError`` to reject it.
        kind: label of the exchange in logs and records ("task", "vlm-count", ...).
        prompt_version: version of the prompt, stored with each record.
        sleep: pause function for the backoff.
        deadline: the step's deadline (None: only the per-request timeout).

    Returns:
        ``(value, None)`` or ``(None, why the last attempt failed)``.
    """
    failure = "no attempt made"
    for attempt in range(1 + settings.retries):
        if attempt and recorder.mode != "replay":
            left = deadline.remaining() if deadline is not None else float("inf")
            sleep(min(settings.retry_backoff_s, left))
        try:
            content = ask(
                settings,
                recorder,
                messages,
                kind=kind,
                prompt_version=prompt_version,
                deadline=deadline,
            )
            log.info("%s reply (attempt %d): %.500s", kind, attempt + 1, content)
            return parse(content), None
        except NoRecordedReplyError as exc:
            log.warning("%s replay: %s", kind, exc)
            return None, str(exc)
        except PlannerError as exc:
            failure = str(exc)
            log.warning("%s attempt %d failed: %s", kind, attempt + 1, exc)
        except Exception as exc:  # never let a backend bug stop the loop
            failure = f"{type(exc).__name__}: {exc}"
            log.exception("%s attempt %d failed unexpectedly", kind, attempt + 1)
    return None, failure
