"""Record/replay of language-model responses (JSONL), so runs repeat without the model.

Each line: ``{"key", "kind", "model", "prompt_version", "content"}`` for an answer or
``{..., "error"}`` for a failed request. The key is the SHA-256 of the canonical JSON of
the messages. Replay serves, per key, the recorded outcomes in their recorded order,
so a run's retries and fallbacks repeat exactly.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections import defaultdict, deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.errors import InvalidInput
from planner.tasks.errors import BackendError, NoRecordedReplyError

log = logging.getLogger(__name__)

MODES = ("off", "record", "replay")


def request_key(messages: list[dict[str, Any]]) -> str:
    """SHA-256 hex of the canonical JSON of ``messages`` (the model name is not part of it,
    so a recording replays whatever model settings the replaying run has)."""
    canon = json.dumps(messages, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canon.encode()).hexdigest()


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


class Recorder:
    """Appends outcomes in record mode, serves them in replay mode, does nothing when off."""

    def __init__(self, settings: RecorderSettings | None = None) -> None:
        self.settings = settings or RecorderSettings()
        self._replay: dict[str, deque[dict[str, Any]]] = defaultdict(deque)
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
            if not isinstance(rec, dict) or not isinstance(rec.get("key"), str):
                raise InvalidInput(f"{path}:{n} has no 'key'")
            if not isinstance(rec.get("content"), str) and not isinstance(rec.get("error"), str):
                raise InvalidInput(f"{path}:{n} has neither 'content' nor 'error'")
            self._replay[rec["key"]].append(rec)

    def replay(self, key: str) -> str:
        """The next recorded content for ``key``.

        Raises:
            NoRecordedReplyError: nothing (more) recorded for this request.
            BackendError: the recorded outcome was a failure (re-raised as recorded).
        """
        queue = self._replay.get(key)
        if not queue:
            raise NoRecordedReplyError(f"no recorded response for request {key[:12]}")
        rec = queue.popleft()
        if "error" in rec and not isinstance(rec.get("content"), str):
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
    ) -> None:
        """Append one outcome (in record mode; a no-op otherwise)."""
        if self.settings.mode != "record":
            return
        rec: dict[str, Any] = {
            "key": key,
            "kind": kind,
            "model": model,
            "prompt_version": prompt_version,
        }
        if content is not None:
            rec["content"] = content
        else:
            rec["error"] = error or "unknown failure"
        try:
            with open(str(self.settings.path), "a", encoding="utf-8") as fh:
                fh.write(json.dumps(rec, sort_keys=True) + "\n")
        except OSError as exc:  # recording must never break the loop
            log.warning("cannot append to the record file %s: %s", self.settings.path, exc)
