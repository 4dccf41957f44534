"""RFC 9457 problem details: the service's exceptions and the handlers that render them.

Every error answer is ``application/problem+json`` with ``type``, ``title``, ``status`` and
``detail`` (plus ``errors`` for validation failures). Nothing a client sends can produce a
5xx; an unexpected internal failure answers a bare 500 problem without a traceback.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any, cast

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import compile_path

from planner.errors import PlannerError

logger = logging.getLogger(__name__)

PROBLEM_MEDIA_TYPE = "application/problem+json"
_TYPE_PREFIX = "urn:sheepdog:problem:"

_HTTP_TITLES = {
    400: "Bad Request",
    401: "UnauthorizedError",
    403: "Forbidden",
    404: "Not Found",
    405: "Method Not Allowed",
    406: "Not Acceptable",
    409: "Conflict",
    413: "Content Too Large",
    415: "Unsupported Media Type",
    422: "Unprocessable Content",
    429: "Too Many Requests",
    500: "Internal Server Error",
    503: "Service Unavailable",
}


class ServiceError(Exception):
    """An error the service answers with a problem document.

    Attributes:
        status: HTTP status code.
        slug: short machine name, appended to the problem ``type`` URI.
        detail: human-readable explanation (what was received, what is valid).
        headers: extra response headers (e.g. ``WWW-Authenticate``).
    """

    status = 400
    slug = "bad-request"

    def __init__(self, detail: str, *, headers: dict[str, str] | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        self.headers = headers


class BadRequestError(ServiceError):
    """The request is malformed (not JSON, wrong content type for a form field, ...)."""


class InvalidRequestError(ServiceError):
    """The request is well formed but its values are not acceptable."""

    status = 422
    slug = "invalid-request"


class UnsupportedMediaError(ServiceError):
    """The body or an uploaded file is not a supported media type."""

    status = 415
    slug = "unsupported-media-type"


class InvalidImageError(ServiceError):
    """The uploaded image is empty, truncated, corrupt or too large in pixels."""

    status = 422
    slug = "invalid-image"


class UnauthorizedError(ServiceError):
    """Missing or wrong bearer token."""

    status = 401
    slug = "unauthorized"


class NotFoundError(ServiceError):
    """The named resource does not exist."""

    status = 404
    slug = "not-found"


class ConflictError(ServiceError):
    """The request conflicts with an existing resource (e.g. an idempotency key)."""

    status = 409
    slug = "conflict"


class TooManyRequestsError(ServiceError):
    """The client has too much work queued; retry after ``Retry-After`` seconds."""

    status = 429
    slug = "too-many-requests"

    def __init__(self, detail: str, retry_after_s: int) -> None:
        super().__init__(detail, headers={"Retry-After": str(int(retry_after_s))})
        self.retry_after_s = int(retry_after_s)


class OverloadedError(ServiceError):
    """The worker pool's queue is full; retry later."""

    status = 503
    slug = "overloaded"


class NotAvailableError(ServiceError):
    """A feature whose backend is not installed or not built in this version."""

    status = 503
    slug = "not-available"


class DeadlineExceededError(ServiceError):
    """A job ran past the service's outer deadline."""

    status = 503
    slug = "deadline-exceeded"


def problem_response(
    status: int,
    detail: str,
    *,
    slug: str | None = None,
    title: str | None = None,
    errors: Sequence[dict[str, Any]] | None = None,
    headers: Mapping[str, str] | None = None,
    instance: str | None = None,
) -> JSONResponse:
    """Build an ``application/problem+json`` response (RFC 9457)."""
    body: dict[str, Any] = {
        "type": _TYPE_PREFIX + (slug or _slugify(_HTTP_TITLES.get(status, "error"))),
        "title": title or _HTTP_TITLES.get(status, "Error"),
        "status": status,
        "detail": detail,
    }
    if instance:
        body["instance"] = instance
    if errors is not None:
        body["errors"] = list(errors)
    return JSONResponse(
        body, status_code=status, headers=dict(headers or {}), media_type=PROBLEM_MEDIA_TYPE
    )


def _slugify(text: str) -> str:
    return text.lower().replace(" ", "-")


def _safe(value: Any) -> Any:
    """JSON-safe copy of a validation error's context (no NaN/inf, no raw bytes)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    if isinstance(value, (list, tuple)):
        return [_safe(v) for v in value]
    return str(value)


def clean_errors(errors: Sequence[Any]) -> list[dict[str, Any]]:
    """Validation errors without the echoed input (it may hold NaN, or be huge).

    Stock FastAPI echoes ``input`` into its 422 body; a NaN there makes the JSON encoder
    fail and the client gets a 500 (NOTES.md). We keep ``loc``, ``msg`` and ``type`` only.
    """
    out = []
    for err in errors:
        e = dict(err) if isinstance(err, dict) else {"msg": str(err)}
        out.append(
            {
                "loc": [_safe(p) for p in e.get("loc", ())],
                "msg": str(e.get("msg", "")),
                "type": str(e.get("type", "value_error")),
            }
        )
    return out


def validation_problem(errors: Sequence[Any]) -> JSONResponse:
    """400 for an unparsable JSON body, 422 for values the schema rejects."""
    cleaned = clean_errors(errors)
    if any(e["type"] == "json_invalid" for e in cleaned):
        return problem_response(
            400, "the request body is not valid JSON", slug="malformed-json", errors=cleaned
        )
    first = cleaned[0] if cleaned else {"loc": [], "msg": "invalid request"}
    where = ".".join(str(p) for p in first["loc"]) or "body"
    return problem_response(
        422,
        f"{where}: {first['msg']}"
        + (f" (and {len(cleaned) - 1} more)" if len(cleaned) > 1 else ""),
        slug="validation-error",
        errors=cleaned,
    )


async def _on_service_error(request: Request, exc: Exception) -> JSONResponse:
    err = cast(ServiceError, exc)
    return problem_response(err.status, err.detail, slug=err.slug, headers=err.headers)


async def _on_request_validation(request: Request, exc: Exception) -> JSONResponse:
    return validation_problem(cast(RequestValidationError, exc).errors())


async def _on_http_exception(request: Request, exc: Exception) -> JSONResponse:
    err = cast(StarletteHTTPException, exc)
    detail = err.detail if isinstance(err.detail, str) else _HTTP_TITLES.get(err.status_code, "")
    slug = "body-too-large" if err.status_code == 413 else None
    headers = dict(err.headers or {})
    if err.status_code == 405:
        headers["Allow"] = ", ".join(_allowed_methods(request))
    return problem_response(err.status_code, detail, slug=slug, headers=headers)


def _allowed_methods(request: Request) -> list[str]:
    """Methods the OpenAPI document gives the request's path (Starlette's own 405 names only
    the first route that matches the path, e.g. GET but not DELETE)."""
    methods: set[str] = set()
    for template, ops in request.app.openapi().get("paths", {}).items():
        regex, _, _ = compile_path(template)
        if regex.match(request.url.path):
            methods |= {m.upper() for m in ops}
    return sorted(methods)


async def _on_planner_error(request: Request, exc: Exception) -> JSONResponse:
    return problem_response(
        422,
        str(exc),
        slug=_kebab(type(exc).__name__),
        title=f"Planner rejected the input ({type(exc).__name__})",
    )


async def _on_unexpected(request: Request, exc: Exception) -> JSONResponse:
    logger.exception("unexpected error on %s %s", request.method, request.url.path)
    return problem_response(500, "internal error; the service log has details")


def _kebab(name: str) -> str:
    return "".join("-" + c.lower() if c.isupper() else c for c in name).lstrip("-")


def install_handlers(app: FastAPI) -> None:
    """Register the problem+json handlers on ``app``."""
    app.add_exception_handler(ServiceError, _on_service_error)
    app.add_exception_handler(RequestValidationError, _on_request_validation)
    app.add_exception_handler(ValidationError, _on_request_validation)
    app.add_exception_handler(StarletteHTTPException, _on_http_exception)
    app.add_exception_handler(PlannerError, _on_planner_error)
    app.add_exception_handler(Exception, _on_unexpected)
