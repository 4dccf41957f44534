"""Record/replay of language-model exchanges (JSONL), so runs repeat without the model.

The first line of an episode is ``{"seq", "event": "session", "planner", "model",
"prompt_version", "vlm_model", "vlm_prompt_version", "step_deadline_s"}``. Each exchange
line: ``{"seq", "key", "kind", "model", "prompt_version", "latency_s", "request",
"content"}`` for an answer or ``{..., "error"}`` for a failed request (a request
the step deadline did not let start is recorded as an error too, so replay repeats it).
``request`` is the messages sent, images replaced by ``"<image sha256:... N bytes>"``. A
fallback adds ``{"seq", "event": "fallback", "kind", "reason"}``. The key is the SHA-256 of
the canonical JSON of the full messages (images included). Replay serves, per key, the
recorded outcomes in their recorded order, so a run's retries and fallbacks repeat exactly.

Whatever the mode, the recorder keeps the episode's exchanges in memory for the report
(:meth:`Recorder.summary`: requests, failures, fallbacks by kind, latency p50/p95).
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections import Counter, defaultdict, deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import InvalidInput
from planner.tasks.errors import BackendError, NoRecordedReplyError

log = logging.getLogger(__name__)

MODES = ("off", "record", "replay")


def request_key(messages: list[dict[str, Any]]) -> str:
    """SHA-256 hex of the canonical JSON of ``messages`` (the model name is not part of it,
    so a recording replays whatever model settings the replaying run has)."""
    canon = json.dumps(messages, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canon.encode()).hexdigest()


def _redact_part(part: Any) -> Any:
    if isinstance(part, dict) and part.get("type") == "image_url":
        url = str(part.get("image_url", {}).get("url", ""))
        digest = hashlib.sha256(url.encode()).hexdigest()[:16]
        return {
            "type": "image_url",
            "image_url": {"url": f"<image sha256:{digest} {len(url)} bytes>"},
        }
    return part


def loggable_messages(messages: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``messages`` with every image replaced by a short digest (for the JSONL record)."""
    out = []
    for m in messages:
        content = m.get("content")
        if isinstance(content, list):
            content = [_redact_part(p) for p in content]
        out.append({**m, "content": content})
    return out


def prompt_texts(messages: list[dict[str, Any]]) -> list[str]:
    """Every text a model reads in ``messages`` (string contents and text parts)."""
    texts = []
    for m in messages:
        content = m.get("content")
        if isinstance(content, str):
            texts.append(content)
        elif isinstance(content, list):
            texts.extend(str(p.get("text", "")) for p in content if isinstance(p, dict))
    return texts


@dataclass(frozen=True)
class RecorderSettings:
    """Attributes: mode ``"off"|"record"|"replay"``; path of the JSONL file."""

    mode: str = "off"
    path: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidInput(f"recorder mode must be one of {MODES}, got {self.mode!r}")
        if self.mode != "off" and not self.path:
            raise InvalidInput(f"recorder mode {self.mode!r} needs a path")


@dataclass(frozen=True)
class Exchange:
    """One request's outcome as the report counts it (latency in seconds)."""

    kind: str
    model: str
    prompt_version: str
    latency_s: float
    ok: bool


class Recorder:
    """Appends exchanges in record mode, serves them in replay mode, and keeps every
    outcome of the episode in memory for :meth:`summary`."""

    def __init__(self, settings: RecorderSettings | None = None) -> None:
        self.settings = settings or RecorderSettings()
        self._replay: dict[str, deque[dict[str, Any]]] = defaultdict(deque)
        self.exchanges: list[Exchange] = []
        self.fallbacks: Counter[str] = Counter()
        self.header: dict[str, Any] = {}
        self.recorded_kinds: set[str] = set()
        self._seq = 0
        if self.settings.mode == "replay":
            self._load(Path(str(self.settings.path)))

    @property
    def mode(self) -> str:
        return self.settings.mode

    def _load(self, path: Path) -> None:
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except OSError as exc:
            raise InvalidInput(f"cannot read the replay file {path}: {exc}") from None
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except ValueError:
                raise InvalidInput(f"{path}:{n} is not JSON") from None
            if isinstance(rec, dict) and "event" in rec:
                if rec["event"] == "session" and not self.header:
                    self.header = rec
                continue  # fallbacks: informational
            if not isinstance(rec, dict) or not isinstance(rec.get("key"), str):
                raise InvalidInput(f"{path}:{n} has no 'key'")
            if not isinstance(rec.get("content"), str) and not isinstance(rec.get("error"), str):
                raise InvalidInput(f"{path}:{n} has neither 'content' nor 'error'")
            self._replay[rec["key"]].append(rec)
            self.recorded_kinds.add(str(rec.get("kind", "")))

    def replay(self, key: str, *, kind: str = "", model: str = "") -> str:
        """The next recorded content for ``key`` (its recorded latency enters the summary).

        Raises:
            NoRecordedReplyError: nothing (more) recorded for this request.
            BackendError: the recorded outcome was a failure (re-raised as recorded).
        """
        queue = self._replay.get(key)
        if not queue:
            raise NoRecordedReplyError(f"no recorded response for request {key[:12]}")
        rec = queue.popleft()
        ok = isinstance(rec.get("content"), str)
        latency = rec.get("latency_s")
        self.exchanges.append(
            Exchange(
                kind or str(rec.get("kind", "")),
                str(rec.get("model", model)),
                str(rec.get("prompt_version", "")),
                float(latency) if isinstance(latency, int | float) else float("nan"),
                ok,
            )
        )
        if not ok:
            raise BackendError(f"recorded failure: {rec['error']}")
        return str(rec["content"])

    def record(
        self,
        key: str,
        *,
        kind: str,
        model: str,
        prompt_version: str,
        content: str | None = None,
        error: str | None = None,
        latency_s: float = 0.0,
        messages: list[dict[str, Any]] | None = None,
    ) -> None:
        """Note one outcome; append it to the file in record mode."""
        self.exchanges.append(Exchange(kind, model, prompt_version, latency_s, content is not None))
        rec: dict[str, Any] = {
            "key": key,
            "kind": kind,
            "model": model,
            "prompt_version": prompt_version,
            "latency_s": round(float(latency_s), 4),
        }
        if messages is not None:
            rec["request"] = loggable_messages(messages)
        if content is not None:
            rec["content"] = content
        else:
            rec["error"] = error or "unknown failure"
        self._write(rec)

    def write_header(self, session: dict[str, Any]) -> None:
        """Record the episode's set-up (planner, models, prompt versions) as a ``session``
        line (record mode only)."""
        self._write({"event": "session", **session})

    def note_fallback(self, kind: str, reason: str) -> None:
        """Count a fallback (the rules or the image processing answered instead)."""
        self.fallbacks[kind] += 1
        self._write({"event": "fallback", "kind": kind, "reason": reason[:300]})

    def _write(self, rec: dict[str, Any]) -> None:
        if self.settings.mode != "record":
            return
        self._seq += 1
        rec = {"seq": self._seq, **rec}
        try:
            with open(str(self.settings.path), "a", encoding="utf-8") as fh:
                fh.write(json.dumps(rec, sort_keys=True) + "\n")
        except OSError as exc:  # recording must never break the loop
            log.warning("cannot append to the record file %s: %s", self.settings.path, exc)

    def summary(self) -> dict[str, Any]:
        """The episode's model figures: requests, failures, fallbacks (total and by kind),
        latency p50/p95 in seconds over the requests (None when there were none)."""
        lat = [e.latency_s for e in self.exchanges if np.isfinite(e.latency_s)]

        def q(p: float) -> float | None:
            return round(float(np.percentile(lat, p)), 4) if lat else None

        return {
            "requests": len(self.exchanges),
            "failures": sum(1 for e in self.exchanges if not e.ok),
            "fallbacks": sum(self.fallbacks.values()),
            "fallbacks_by_kind": dict(sorted(self.fallbacks.items())),
            "latency_p50_s": q(50),
            "latency_p95_s": q(95),
        }
