"""One validated exchange with a model: ask (or replay), record, parse, retry.

Shared by the LLM task planner and the VLM check. ``ask_validated`` never raises a backend
failure: it returns ``(value, None)`` on success and ``(None, reason)`` after the last
failed attempt, so callers fall back explicitly.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any, TypeVar

from planner.errors import PlannerError
from planner.tasks.chat import LLMSettings, complete
from planner.tasks.errors import BackendError, NoRecordedReplyError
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
) -> str:
    """One answer for ``messages``: from the replay file, or the endpoint (then recorded).

    Raises:
        BackendError: transport/HTTP failure, timeout, oversized reply, or nothing recorded.
    """
    key = request_key(messages)
    if recorder.mode == "replay":
        return recorder.replay(key)
    try:
        content = complete(settings, messages)
    except BackendError as exc:
        recorder.record(
            key, kind=kind, model=settings.model, prompt_version=prompt_version, error=str(exc)
        )
        raise
    recorder.record(
        key, kind=kind, model=settings.model, prompt_version=prompt_version, content=content
    )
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

    Returns:
        ``(value, None)`` or ``(None, why the last attempt failed)``.
    """
    failure = "no attempt made"
    for attempt in range(1 + settings.retries):
        if attempt:
            sleep(settings.retry_backoff_s)
        try:
            content = ask(settings, recorder, messages, kind=kind, prompt_version=prompt_version)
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
