"""The OpenAPI document: problem+json error responses and the two-form request bodies.

FastAPI declares its own ``application/json`` 422 body; every error here is RFC 9457
``application/problem+json`` instead, so the generated document is rewritten: each 4xx/5xx
answer of every operation refers to the ``Problem`` schema under that media type, and the
routes reading JSON-or-multipart bodies get both media types in their ``requestBody``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel

from service.errors import PROBLEM_MEDIA_TYPE
from service.schemas import Problem

_REF = "#/components/schemas/{model}"
_DESCRIPTIONS = {
    "400": "Malformed request (not JSON, bad multipart)",
    "401": "Missing or wrong bearer token",
    "404": "No such resource",
    "405": "Method not allowed",
    "409": "Conflicts with an existing resource",
    "413": "Request body too large",
    "415": "Unsupported media type",
    "422": "Invalid values",
    "429": "Too much work queued by this client; retry after Retry-After seconds",
    "503": "Overloaded, deadline exceeded, or feature not available",
}

_RETRY_AFTER = {
    "description": "seconds to wait before retrying",
    "required": True,
    "schema": {"type": "integer", "minimum": 1, "maximum": 3600},
}


def _add_model(components: dict[str, Any], model: type[BaseModel]) -> dict[str, str]:
    schema = model.model_json_schema(ref_template=_REF)
    for name, sub in schema.pop("$defs", {}).items():
        components.setdefault(name, sub)
    components.setdefault(model.__name__, schema)
    return {"$ref": _REF.format(model=model.__name__)}


def _form_schema(model: type[BaseModel]) -> dict[str, Any]:
    """Multipart schema: the ``image`` file plus the model's fields as form values."""
    props: dict[str, Any] = {
        "image": {"type": "string", "format": "binary", "description": "PNG or JPEG"}
    }
    for name, field in model.model_fields.items():
        ann = field.annotation
        if ann is int:
            meta = {"type": "integer"}
            for m in field.metadata:
                for attr, key in (("ge", "minimum"), ("le", "maximum")):
                    if getattr(m, attr, None) is not None:
                        meta[key] = getattr(m, attr)
            props[name] = meta
        else:
            props[name] = {"type": "string", "description": f"JSON text of {name}"}
    # unknown form fields are refused (the options models forbid extra fields): say so
    return {
        "type": "object",
        "properties": props,
        "required": ["image", *(n for n, f in model.model_fields.items() if f.is_required())],
        "additionalProperties": False,
    }


def install_openapi(
    app: FastAPI,
    two_form_bodies: dict[str, tuple[type[BaseModel], type[BaseModel]]],
    error_codes: Mapping[tuple[str, str], Iterable[int]],
) -> None:
    """Replace ``app.openapi`` with the rewritten document (built once, then cached).

    Args:
        app: the application.
        two_form_bodies: path -> (JSON model, multipart options model) for POST routes that
            read their own body.
        error_codes: (method, path) -> extra error statuses the operation can answer.
    """

    def openapi() -> dict[str, Any]:
        if app.openapi_schema:
            return app.openapi_schema
        doc = get_openapi(
            title=app.title,
            version=app.version,
            description=app.description,
            routes=app.routes,
        )
        components = doc.setdefault("components", {}).setdefault("schemas", {})
        problem_ref = _add_model(components, Problem)
        for path, (json_model, form_model) in two_form_bodies.items():
            op = doc["paths"][path]["post"]
            op["requestBody"] = {
                "required": True,
                "content": {
                    "application/json": {"schema": _add_model(components, json_model)},
                    "multipart/form-data": {"schema": _form_schema(form_model)},
                },
            }
        for path, ops in doc["paths"].items():
            for method, op in ops.items():
                responses = op.setdefault("responses", {})
                for code in error_codes.get((method.upper(), path), ()):
                    responses.setdefault(str(code), {"description": _DESCRIPTIONS[str(code)]})
                for code, resp in responses.items():
                    if code[0] in "45" and not (path == "/readyz" and code == "503"):
                        resp["content"] = {PROBLEM_MEDIA_TYPE: {"schema": problem_ref}}
                        resp["description"] = _DESCRIPTIONS.get(code, resp.get("description", ""))
                    if code == "429":
                        resp["headers"] = {"Retry-After": _RETRY_AFTER}
        for unused in ("HTTPValidationError", "ValidationError"):
            components.pop(unused, None)
        app.openapi_schema = doc
        return doc

    app.openapi = openapi  # type: ignore[method-assign]
