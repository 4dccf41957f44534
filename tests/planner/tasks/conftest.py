"""Shared fixtures: a tiny OpenAI-compatible chat server on 127.0.0.1 and scene stand-ins.

The server speaks real HTTP (``http.server`` in a thread). Tests queue the replies it gives,
one per request: a chat completion with given content, raw bytes, an HTTP status, an
oversized body, or silence (no answer until the test ends, so the client times out).
"""

from __future__ import annotations

import json
import threading
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from types import SimpleNamespace

import numpy as np
import pytest

from planner.tasks.knowledge_graph import observe
from planner.tasks.state import TaskState
from planner.workspace import default_workspace


class FakeChat:
    """Reply script and request log of the fake server."""

    def __init__(self) -> None:
        self.replies: deque[tuple[str, object]] = deque()
        self.requests: list[dict[str, object]] = []
        self.release = threading.Event()
        self.url = ""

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
        kind, value = fake.replies.popleft() if fake.replies else ("status", 503)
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


@pytest.fixture
def fake_chat():
    """A running fake chat-completions server; ``fake_chat.url`` is its ``/v1`` base URL."""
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


def stand_in_group(count, centroid, cohesiveness, density=0.6, area=0.01):
    """A group with the attributes the knowledge graph reads (values chosen by the test)."""
    return SimpleNamespace(
        particle_count=count,
        centroid=np.array(centroid, dtype=float),
        cohesion=SimpleNamespace(
            density=density,
            regularity=cohesiveness / density,
            cohesiveness=cohesiveness,
        ),
        area=area,
        occupied_area=area * density,
    )


def stand_in_scene(*groups):
    return SimpleNamespace(groups=tuple(groups), frame="table")


def graph_of(groups=(), state=None, **kwargs):
    """Knowledge graph of stand-in groups in the default cell."""
    return observe(stand_in_scene(*groups), default_workspace(), state or TaskState(), **kwargs)


@pytest.fixture
def workspace():
    return default_workspace()


@pytest.fixture(scope="session")
def cell():
    """Helpers: ``cell.group(count, centroid, cohesiveness)``, ``cell.graph(groups, state)``."""
    return SimpleNamespace(group=stand_in_group, scene=stand_in_scene, graph=graph_of)
