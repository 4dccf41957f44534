"""A minimal client for any OpenAI-compatible ``/chat/completions`` endpoint (stdlib only).

``urllib.request`` with an explicit timeout, a byte cap on the reply and an overall
deadline while reading; the API key goes only into the ``Authorization`` header and never
into a log line or ``repr``.
"""

from __future__ import annotations

import json
import logging
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.errors import InvalidInput
from planner.tasks.errors import BackendError, BackendTimeoutError, InvalidReplyError

log = logging.getLogger(__name__)

Message = dict[str, Any]


@dataclass(frozen=True)
class LLMSettings:
    """Where and how to reach the model.

    Attributes:
        base_url: endpoint root, e.g. ``http://127.0.0.1:8080/v1`` (``/chat/completions`` is
            appended); http or https only.
        model: model name sent in the request.
        api_key: bearer token, or "" for none (local servers). Hidden from ``repr``.
        timeout_s: per-request deadline (connect + read), seconds.
        retries: further attempts after a failed one (0..10).
        retry_backoff_s: pause before each retry, seconds.
        max_reply_bytes: larger HTTP bodies are rejected as oversized.
        max_content_chars: larger message contents are rejected as oversized.
        temperature: sampling temperature (0 for repeatable answers).
        max_tokens: completion budget sent to the server.
    """

    base_url: str
    model: str = "gpt-4o"
    api_key: str = field(default="", repr=False)
    timeout_s: float = 10.0
    retries: int = 1
    retry_backoff_s: float = 0.2
    max_reply_bytes: int = 65536
    max_content_chars: int = 4096
    temperature: float = 0.0
    max_tokens: int = 256

    def __post_init__(self) -> None:
        url = urllib.parse.urlparse(self.base_url)
        if url.scheme not in ("http", "https") or not url.netloc:
            raise InvalidInput(f"base_url must be an http(s) URL, got {self.base_url!r}")
        if not isinstance(self.model, str) or not self.model:
            raise InvalidInput("model must be a non-empty string")
        if not isinstance(self.api_key, str):
            raise InvalidInput("api_key must be a string")
        if not (np.isfinite(self.timeout_s) and 0 < self.timeout_s <= 600):
            raise InvalidInput(f"timeout_s must be in (0, 600] seconds, got {self.timeout_s}")
        if isinstance(self.retries, bool) or not isinstance(self.retries, int):
            raise InvalidInput(f"retries must be an integer 0..10, got {self.retries!r}")
        if not 0 <= self.retries <= 10:
            raise InvalidInput(f"retries must be an integer 0..10, got {self.retries}")
        if not (np.isfinite(self.retry_backoff_s) and 0 <= self.retry_backoff_s <= 60):
            raise InvalidInput(f"retry_backoff_s must be in [0, 60], got {self.retry_backoff_s}")
        if self.max_reply_bytes < 256 or self.max_content_chars < 16:
            raise InvalidInput("max_reply_bytes must be >= 256 and max_content_chars >= 16")
        if not (np.isfinite(self.temperature) and 0 <= self.temperature <= 2):
            raise InvalidInput(f"temperature must be in [0, 2], got {self.temperature}")
        if not 1 <= self.max_tokens <= 100000:
            raise InvalidInput(f"max_tokens must be 1..100000, got {self.max_tokens}")

    @classmethod
    def from_environ(
        cls,
        environ: Mapping[str, str],
        *,
        base_url: str | None = None,
        model: str | None = None,
        prefix: str = "SHEEPDOG_LLM",
        **overrides: Any,
    ) -> LLMSettings:
        """Settings with the key (and, unless given, URL and model) from the environment.

        Reads ``<prefix>_URL``, ``<prefix>_MODEL`` and ``<prefix>_API_KEY`` (then
        ``SHEEPDOG_LLM_API_KEY``, then ``OPENAI_API_KEY``), so the key never appears on a
        command line; ``prefix="SHEEPDOG_VLM"`` configures the VLM.

        Raises:
            InvalidInput: no base URL anywhere, or an invalid value.
        """
        url = base_url or environ.get(f"{prefix}_URL")
        if not url:
            raise InvalidInput(f"no base URL: pass one or set {prefix}_URL")
        key = (
            environ.get(f"{prefix}_API_KEY")
            or environ.get("SHEEPDOG_LLM_API_KEY")
            or environ.get("OPENAI_API_KEY")
            or ""
        )
        name = model or environ.get(f"{prefix}_MODEL") or "gpt-4o"
        return cls(base_url=url, model=name, api_key=key, **overrides)

    @property
    def endpoint(self) -> str:
        """The full chat-completions URL."""
        return self.base_url.rstrip("/") + "/chat/completions"


class _NoRedirect(urllib.request.HTTPRedirectHandler):
    """Refuse redirects: they would carry the Authorization header to another URL."""

    def redirect_request(self, *args: Any, **kwargs: Any) -> None:
        return None


def _read_capped(resp: Any, limit: int, deadline: float) -> bytes:
    chunks: list[bytes] = []
    size = 0
    while True:
        if time.monotonic() > deadline:
            raise BackendTimeoutError("the reply did not arrive within the timeout")
        # read1 returns after one socket read, so a server trickling bytes cannot hold a
        # read past the deadline (read(n) would wait for all n bytes)
        chunk = resp.read1(8192) if hasattr(resp, "read1") else resp.read(8192)
        if not chunk:
            return b"".join(chunks)
        size += len(chunk)
        if size > limit:
            raise InvalidReplyError(f"oversized reply: more than {limit} bytes")
        chunks.append(chunk)


def complete(settings: LLMSettings, messages: list[Message]) -> str:
    """One chat-completions request; returns the first choice's message content.

    Raises:
        BackendTimeoutError: no complete answer within ``settings.timeout_s``.
        BackendError: connection failure or an HTTP error status.
        InvalidReplyError: oversized body/content, or a body that is not a chat completion.
    """
    body = json.dumps(
        {
            "model": settings.model,
            "messages": messages,
            "temperature": settings.temperature,
            "max_tokens": settings.max_tokens,
        }
    ).encode()
    headers = {"Content-Type": "application/json", "Accept": "application/json"}
    if settings.api_key:
        headers["Authorization"] = f"Bearer {settings.api_key}"
    req = urllib.request.Request(settings.endpoint, data=body, headers=headers, method="POST")
    deadline = time.monotonic() + settings.timeout_s
    try:
        opener = urllib.request.build_opener(_NoRedirect)
        with opener.open(req, timeout=settings.timeout_s) as resp:
            raw = _read_capped(resp, settings.max_reply_bytes, deadline)
    except urllib.error.HTTPError as exc:
        raise BackendError(f"HTTP {exc.code} from {settings.endpoint}") from None
    except TimeoutError:
        raise BackendTimeoutError(
            f"no answer from {settings.endpoint} within {settings.timeout_s} s"
        ) from None
    except urllib.error.URLError as exc:
        if isinstance(exc.reason, TimeoutError):
            raise BackendTimeoutError(
                f"no answer from {settings.endpoint} within {settings.timeout_s} s"
            ) from None
        raise BackendError(f"cannot reach {settings.endpoint}: {exc.reason}") from None
    except (OSError, ValueError) as exc:  # reset connections, malformed HTTP
        raise BackendError(f"transport failure talking to {settings.endpoint}: {exc}") from None
    try:
        data = json.loads(raw)
        content = data["choices"][0]["message"]["content"]
    except (ValueError, KeyError, IndexError, TypeError):
        raise InvalidReplyError(f"not a chat completion: {raw[:120]!r}") from None
    if not isinstance(content, str):
        raise InvalidReplyError(f"message content must be a string, got {type(content).__name__}")
    if len(content) > settings.max_content_chars:
        raise InvalidReplyError(
            f"oversized content: {len(content)} characters > {settings.max_content_chars}"
        )
    return content
