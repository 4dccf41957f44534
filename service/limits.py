"""Request-body size limit as a pure ASGI middleware (plain and chunked bodies).

Neither uvicorn nor FastAPI caps the body (NOTES.md). A declared ``Content-Length`` above
the cap is answered 413 before the app runs; a chunked body is counted as it streams and
the first chunk past the cap raises Starlette's ``HTTPException(413)`` from ``receive``,
which FastAPI's body readers let through (any other exception there would become a 400).
"""

from __future__ import annotations

from starlette.exceptions import HTTPException
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.errors import problem_response


class BodySizeLimit:
    """Reject request bodies larger than ``max_bytes`` with 413 problem+json.

    Args:
        app: the wrapped ASGI app.
        max_bytes: largest accepted body, bytes.
    """

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = _content_length(scope)
        if declared == -1:
            await problem_response(400, "Content-Length must be a non-negative integer")(
                scope, receive, send
            )
            return
        if declared is not None and declared > self.max_bytes:
            await self._too_large(declared)(scope, receive, send)
            return

        received = 0
        started = False

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    raise HTTPException(413, self._detail(f"more than {received}"))
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except HTTPException as exc:
            if exc.status_code != 413 or started:
                raise
            await self._too_large(received)(scope, receive, send)

    def _detail(self, got: object) -> str:
        return f"request body must be at most {self.max_bytes} bytes, got {got} bytes"

    def _too_large(self, got: object) -> JSONResponse:
        return problem_response(413, self._detail(got), slug="body-too-large")


def _content_length(scope: Scope) -> int | None:
    """The declared body length; None when absent, -1 when not a valid integer."""
    for name, value in scope.get("headers", ()):
        if name == b"content-length":
            try:
                n = int(value)
            except ValueError:
                return -1
            return n if n >= 0 else -1
    return None
