"""Multipart option fields: JSON text whose shape the OpenAPI schema states as a pattern.

A multipart field is a string, so the form schema cannot type ``gate`` as an array; it can
say which strings are accepted. :func:`json_text_pattern` turns a field's JSON Schema (the
subset the option models use: bounded numbers, fixed and bounded arrays, nullable values)
into a regular expression of the JSON texts that satisfy it, and the service refuses form
text that does not match (:func:`check_form_text`) before parsing it, so the published
pattern and the server agree exactly. Numbers are decimals as ``json.dumps`` writes them
inside the bounds (any fraction, a negative exponent), with at most as many integer digits
as the bound allows; JSON whitespace may surround every token.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

from pydantic import BaseModel

from service.errors import InvalidRequestError

_WS = r"[ \t\n\r]*"
_FRACTION = r"(?:\.[0-9]+)?"
# a negative exponent down to e-307 (below it a non-zero mantissa would underflow to 0)
_NEG_EXPONENT = r"(?:[eE]-0*(?:[0-9]{1,2}|[12][0-9]{2}|30[0-7]))?"


def _number(schema: dict[str, Any]) -> str:
    low = schema.get("minimum", schema.get("exclusiveMinimum"))
    high = schema.get("maximum")
    if low is None or high is None or low > 0 or high <= 0:
        raise ValueError(f"form fields need numbers bounded by [-m or 0, m], got {schema}")
    if low < 0 and low != -high:
        raise ValueError(f"form field numbers need symmetric bounds, got {schema}")
    digits = max(int(math.floor(math.log10(high))), 1)
    # every number below 10**digits, and the bound itself when it is a whole number
    edge = f"|{int(high)}(?:\\.0+)?" if float(high).is_integer() else ""
    lead = rf"(?:[1-9][0-9]{{0,{digits - 1}}}{_FRACTION}{edge})"
    if "exclusiveMinimum" in schema:  # strictly positive: a non-zero digit somewhere
        return rf"(?:0\.[0-9]{{0,300}}[1-9][0-9]*|{lead}{_NEG_EXPONENT})"
    sign = "-?" if low < 0 else ""
    return rf"{sign}(?:0{_FRACTION}|{lead})(?:[eE]-[0-9]+)?"


def _array(items: list[str]) -> str:
    return r"\[" + _WS + (_WS + "," + _WS).join(items) + _WS + r"\]"


def json_text_pattern(schema: dict[str, Any], defs: dict[str, Any] | None = None) -> str:
    """A regular expression (no anchors) of the JSON texts valid under ``schema``.

    Raises:
        ValueError: a schema outside the supported subset (so a new field fails at start-up).
    """
    defs = defs or {}
    if "$ref" in schema:
        return json_text_pattern(defs[schema["$ref"].rsplit("/", 1)[-1]], defs)
    if "enum" in schema or "const" in schema:  # a choice of JSON values, spelled exactly
        values = schema["enum"] if "enum" in schema else [schema["const"]]
        return "(?:" + "|".join(re.escape(json.dumps(v)) for v in values) + ")"
    if "anyOf" in schema:
        return "(?:" + "|".join(json_text_pattern(s, defs) for s in schema["anyOf"]) + ")"
    kind = schema.get("type")
    if kind == "null":
        return "null"
    if kind == "number":
        return _number(schema)
    if kind == "array" and "prefixItems" in schema:
        return _array([json_text_pattern(s, defs) for s in schema["prefixItems"]])
    if kind == "array" and "items" in schema:
        item = json_text_pattern(schema["items"], defs)
        lo, hi = schema.get("minItems", 0), schema.get("maxItems")
        if hi is None:
            raise ValueError(f"form arrays need maxItems, got {schema}")
        more = f"(?:{_WS},{_WS}{item}){{{max(lo - 1, 0)},{hi - 1}}}"
        body = f"{item}{more}" if lo >= 1 else f"(?:{item}{more})?"
        return r"\[" + _WS + body + _WS + r"\]"
    raise ValueError(f"no JSON-text pattern for form field schema {schema}")


def form_patterns(model: type[BaseModel]) -> dict[str, str]:
    """Field name -> pattern (no anchors) for the non-integer fields of a form model."""
    schema = model.model_json_schema()
    defs = schema.get("$defs", {})
    return {
        name: _WS + json_text_pattern(prop, defs) + _WS
        for name, prop in schema["properties"].items()
        if prop.get("type") != "integer"
    }


_COMPILED: dict[type[BaseModel], dict[str, re.Pattern[str]]] = {}


def check_form_text(model: type[BaseModel], name: str, text: str) -> None:
    """Refuse form text the published pattern does not admit (422 ``invalid-request``).

    Raises:
        InvalidRequestError: ``text`` does not match ``name``'s pattern.
    """
    if model not in _COMPILED:
        _COMPILED[model] = {k: re.compile(p) for k, p in form_patterns(model).items()}
    pattern = _COMPILED[model].get(name)
    if pattern is not None and pattern.fullmatch(text) is None:
        raise InvalidRequestError(
            f"form field {name!r} must be JSON text of the shape the schema's pattern states "
            f"(plain decimal numbers, e.g. [0.2, 0.0]), got {text[:40]!r}"
        )
