"""Reading the two request forms of ``/v1/analyze`` and ``/v1/plan``: JSON or multipart.

FastAPI cannot declare one body that is either JSON or a multipart upload, so these routes
read the body here and validate it with the pydantic models of :mod:`service.schemas`; the
OpenAPI document declares both media types (see :mod:`service.openapi`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, TypeVar

from fastapi import Request
from pydantic import BaseModel
from starlette.datastructures import UploadFile

from service.errors import BadRequestError, InvalidRequestError, UnsupportedMediaError
from service.form_fields import check_form_text

M = TypeVar("M", bound=BaseModel)
J = TypeVar("J", bound=BaseModel)

#: Form fields accepted next to the image (a bound for the multipart parser).
MAX_FORM_FIELDS = 32


@dataclass(frozen=True)
class ImageUpload:
    """A multipart upload: the raw image bytes, its declared type, and the other fields."""

    data: bytes
    content_type: str | None
    options: Any
    background: bytes | None = None  # optional file part ``background``: the empty table


def media_type(request: Request) -> str:
    """The request's media type, lower case, without parameters."""
    return request.headers.get("content-type", "").split(";")[0].strip().lower()


def parse_json(body: bytes) -> Any:
    """Parse a JSON body.

    Raises:
        BadRequestError: empty, not UTF-8, not JSON, nested too deeply, or an integer with
            more digits than Python converts (4300).
    """
    if not body.strip():
        raise BadRequestError("the request body is empty; send a JSON object")
    try:
        return json.loads(body)
    except RecursionError:
        raise BadRequestError("the request body's JSON is nested too deeply") from None
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError, over-long integers
        raise BadRequestError(f"the request body is not valid JSON: {exc}") from None


async def read_json_or_image(
    request: Request, json_model: type[J], form_model: type[M], max_part_bytes: int
) -> J | ImageUpload:
    """Validate a JSON body with ``json_model`` or a multipart form with ``form_model``.

    Multipart: the file part ``image``, an optional file part ``background`` (a frame of
    the empty table) and optional fields, each holding a JSON value (``harmonics=7``,
    ``gate=[0.2, 0]``), validated together as ``form_model``.

    Raises:
        BadRequestError: malformed JSON or multipart, no ``image`` part.
        UnsupportedMediaError: neither ``application/json`` nor ``multipart/form-data``.
        pydantic.ValidationError: values the model rejects (rendered as 422).
    """
    mt = media_type(request)
    if mt == "application/json" or mt.endswith("+json"):
        return json_model.model_validate(parse_json(await request.body()))
    if mt != "multipart/form-data":
        raise UnsupportedMediaError(
            f"send application/json or multipart/form-data, got {mt or 'no content type'!r}"
        )
    form = await request.form(max_files=2, max_fields=MAX_FORM_FIELDS, max_part_size=max_part_bytes)
    try:
        image = form.get("image")
        if not isinstance(image, UploadFile):
            raise BadRequestError("the multipart form needs a file part named 'image'")
        fields: dict[str, Any] = {}
        background = form.get("background")
        if background is not None and not isinstance(background, UploadFile):
            raise InvalidRequestError("form field 'background' must be a file (the empty table)")
        for key, value in form.multi_items():
            if key in ("image", "background"):
                if len(form.getlist(key)) > 1:
                    raise InvalidRequestError(f"form field {key!r} is given more than once")
                continue
            if key in fields:
                raise InvalidRequestError(f"form field {key!r} is given more than once")
            if not isinstance(value, str):
                raise InvalidRequestError(f"form field {key!r} must be a value, not a file")
            check_form_text(form_model, key, value)
            try:
                fields[key] = json.loads(value)
            except (ValueError, RecursionError):
                raise InvalidRequestError(
                    f"form field {key!r} must hold a JSON value (e.g. 5 or [0.2, 0]), "
                    f"got {value[:40]!r}"
                ) from None
        options = form_model.model_validate(fields)
        data = await image.read()
        empty = None if background is None else await background.read()
        return ImageUpload(data=data, content_type=image.content_type, options=options,
                           background=empty)  # fmt: skip
    finally:
        await form.close()
