"""Test-wide settings: under CI (``CI`` set, as .ci/run runs) hypothesis draws the same
examples every run, so a red CI is reproducible and never depends on chance; locally it
explores new examples each run (and keeps the failures it finds in .hypothesis/).

``fake_chat``: a tiny OpenAI-compatible chat server on 127.0.0.1 (``http.server`` in a
thread, real HTTP). Tests queue the replies it gives, one per request: a chat completion with
given content, raw bytes, an HTTP status, an oversized body, or silence (no answer until the
test ends, so the client times out); a ``responder`` callable may answer instead.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
from collections import deque
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest
from hypothesis import settings

SPEC_REPORT_FIELDS = (
    "seed",
    "strategy",
    "particles_total",
    "particles_in_box",
    "success",
    "actions",
    "sim_time_s",
    "wall_time_s",
    "cohesion",
    "clusters_max",
    "cohesion_trace",
    "action_trace",
)
"""The fields every report.json / eval row has, copied from ../shared/spec/README.md."""

# no deadline anywhere: tests never assert wall-clock times, and a slow example on a
# loaded 2-core machine must not fail a run
settings.register_profile("local", deadline=None)
settings.register_profile("ci", derandomize=True, database=None, print_blob=True, deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "local")


@pytest.fixture
def spec_report_fields() -> tuple[str, ...]:
    """The spec's report row fields (see ``SPEC_REPORT_FIELDS``)."""
    return SPEC_REPORT_FIELDS


class FakeChat:
    """Reply script and request log of the fake server."""

    def __init__(self) -> None:
        self.replies: deque[tuple[str, object]] = deque()
        self.requests: list[dict[str, object]] = []
        self.release = threading.Event()
        self.url = ""
        self.responder = (
            None  # callable(request json) -> (kind, value), used when no reply is queued
        )

    def content(self, text: str) -> None:
        self.replies.append(("content", text))

    def decision(self, **fields: object) -> None:
        self.content(json.dumps(fields))

    def raw(self, body: bytes) -> None:
        self.replies.append(("raw", body))

    def status(self, code: int) -> None:
        self.replies.append(("status", code))

    def oversized(self, chars: int = 1_000_000) -> None:
        self.replies.append(("oversized", chars))

    def silent(self) -> None:
        self.replies.append(("silent", None))

    def trickle(self, interval_s: float = 0.05) -> None:
        """Headers at once, then one body byte every ``interval_s`` (never finishing soon)."""
        self.replies.append(("trickle", interval_s))


class _Handler(BaseHTTPRequestHandler):
    server: _Server

    def log_message(self, format: str, *args: object) -> None:  # noqa: A002 - quiet
        pass

    def _send(self, code: int, payload: bytes) -> None:
        try:
            self.send_response(code)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(payload)))
            if 300 <= code < 400:  # send the client back to the endpoint itself
                self.send_header("Location", self.server.fake.url + "/chat/completions")
            self.end_headers()
            self.wfile.write(payload)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client gave up (oversized or timed out)

    def do_GET(self) -> None:  # noqa: N802 - http.server API; only a followed redirect GETs
        self.server.fake.requests.append(
            {"path": self.path, "headers": dict(self.headers), "json": None}
        )
        self._send(405, b'{"error": {"message": "POST only"}}')

    def do_POST(self) -> None:  # noqa: N802 - http.server API
        fake = self.server.fake
        body = self.rfile.read(int(self.headers.get("Content-Length", "0")))
        fake.requests.append(
            {"path": self.path, "headers": dict(self.headers), "json": json.loads(body)}
        )
        if fake.replies:
            kind, value = fake.replies.popleft()
        elif fake.responder is not None:
            kind, value = fake.responder(fake.requests[-1]["json"])
        else:
            kind, value = ("status", 503)
        if kind == "silent":
            fake.release.wait(20)
            return
        if kind == "trickle":
            try:
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", "100000")
                self.end_headers()
                while not fake.release.wait(float(value)):  # type: ignore[arg-type]
                    self.wfile.write(b" ")
                    self.wfile.flush()
            except (BrokenPipeError, ConnectionResetError):
                pass
            return
        if kind == "status":
            self._send(int(value), b'{"error": {"message": "scripted failure"}}')  # type: ignore[call-overload]
            return
        if kind == "raw":
            self._send(200, value)  # type: ignore[arg-type]
            return
        content = "x" * int(value) if kind == "oversized" else value  # type: ignore[call-overload]
        payload = {
            "id": "chatcmpl-test",
            "object": "chat.completion",
            "model": fake.requests[-1]["json"]["model"],  # type: ignore[index]
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": content},
                    "finish_reason": "stop",
                }
            ],
        }
        self._send(200, json.dumps(payload).encode())


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    fake: FakeChat


@contextlib.contextmanager
def serve_fake_chat() -> Iterator[FakeChat]:
    """Run a fake chat-completions server for the duration of the block."""
    server = _Server(("127.0.0.1", 0), _Handler)
    server.fake = FakeChat()
    server.fake.url = f"http://127.0.0.1:{server.server_address[1]}/v1"
    thread = threading.Thread(target=server.serve_forever, args=(0.02,), daemon=True)
    thread.start()
    try:
        yield server.fake
    finally:
        server.fake.release.set()
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)


@pytest.fixture
def fake_chat():
    """A running fake chat-completions server; ``fake_chat.url`` is its ``/v1`` base URL."""
    with serve_fake_chat() as fake:
        yield fake


@pytest.fixture(scope="module")
def fake_chat_module():
    """A fake chat server shared by one test module (for tests that share an episode)."""
    with serve_fake_chat() as fake:
        yield fake
