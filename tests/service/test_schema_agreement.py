"""The OpenAPI document says what the server accepts (issue 20's schemathesis findings)."""

from __future__ import annotations

import json
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from service.form_fields import form_patterns, json_text_pattern
from service.schemas import PlanImageOptions


@pytest.fixture
def doc(client):
    return client.get("/openapi.json").json()


def _form(doc, path):
    return doc["paths"][path]["post"]["requestBody"]["content"]["multipart/form-data"]


def test_integral_float_harmonics_is_accepted_as_json_schema_says(client, h):
    """``5.0`` is an ``integer`` in JSON Schema; the server refused it (422 int_type)."""
    scene = {"particles": h.pile(30).tolist(), "particle_radius": 0.0065}
    r = client.post("/v1/analyze:batch", json={"harmonics": 5.0, "scenes": [scene]})
    assert r.status_code == 200, r.text
    assert r.json()["results"][0]["groups"][0]["fourier"]["harmonics"] == 5
    for bad in (5.5, True, "5"):
        r = client.post("/v1/analyze:batch", json={"harmonics": bad, "scenes": [scene]})
        assert r.status_code == 422, bad


@pytest.mark.parametrize("path", ["/v1/analyze", "/v1/plan"])
def test_empty_form_field_is_outside_the_published_pattern(client, doc, h, path):
    """An empty ``H_table_pixel`` was schema-valid (any string) and answered 422."""
    prop = _form(doc, path)["schema"]["properties"]["H_table_pixel"]
    assert re.search(prop["pattern"], "") is None
    assert re.search(prop["pattern"], "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]")
    assert re.search(prop["pattern"], "null")
    png = h.encode(h.disc_image([[100, 100]], 6))
    r = client.post(path, files={"image": ("a.png", png, "image/png")}, data={"H_table_pixel": ""})
    assert r.status_code == 422
    assert "H_table_pixel" in h.problem_of(r)["detail"]


def test_image_part_names_its_media_types(doc):
    for path in ("/v1/analyze", "/v1/plan"):
        assert _form(doc, path)["encoding"]["image"]["contentType"] == "image/png, image/jpeg"


def test_distinct_points_are_in_the_schema_and_enforced(client, doc, h):
    schemas = doc["components"]["schemas"]
    assert schemas["CohesionRequest"]["properties"]["contour"]["uniqueItems"] is True
    assert schemas["RefineRequest"]["properties"]["waypoints"]["uniqueItems"] is True
    assert schemas["RefineRequest"]["properties"]["walls"]["items"]["uniqueItems"] is True
    r = client.post(
        "/v1/cohesion", json={"contour": [[0, 0], [0, 0], [1, 1]], "occupied_area": 0.1}
    )
    assert r.status_code == 422
    assert h.problem_of(r)["errors"][0]["loc"][:2] == ["body", "contour"]
    r = client.post(
        "/v1/refine",
        json={"waypoints": [[0, 0], [0.1, 0]], "start": [0, 0, 0], "walls": [[[1, 1], [1, 1]]]},
    )
    assert r.status_code == 422
    assert "two ends must differ" in h.problem_of(r)["detail"]


def test_every_rule_is_published_on_its_operation(doc):
    from service.rules import RULES

    for (method, path), rules in RULES.items():
        op = doc["paths"][path][method.lower()]
        published = op["x-rejections"]
        assert [r["type"].rsplit(":", 1)[-1] for r in published] == [r.slug for r in rules]
        for status in {r.status for r in rules}:
            text = op["responses"][str(status)]["description"]
            assert all(r.rule in text for r in rules if r.status == status)


PATTERNS = form_patterns(PlanImageOptions)


@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_text_the_pattern_admits_is_json_the_model_accepts(data):
    """Every string the published pattern admits parses to a value the field accepts (a
    zero-length wall excepted: a documented rule a pattern cannot state)."""
    name = data.draw(st.sampled_from(sorted(PATTERNS)))
    text = data.draw(st.from_regex(re.compile(PATTERNS[name]), fullmatch=True))
    value = json.loads(text)
    fields = {"gate": [0.2, 0.0], name: value}
    try:
        PlanImageOptions.model_validate(fields)
    except ValidationError as exc:
        assert name == "walls" and "two ends must differ" in str(exc), (name, text, exc)


@settings(max_examples=200)
@given(
    h=st.lists(
        st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=3, max_size=3),
        min_size=3,
        max_size=3,
    ),
    # positive lengths the pattern states: 1e-307 and up (no subnormals, which 1e-324 is not)
    tool=st.floats(min_value=1e-307, max_value=1e6),
)
def test_what_json_dumps_writes_matches_the_pattern(h, tool):
    """HTTP clients in Python send ``json.dumps`` of floats: ``1.2e-05``,
    ``0.0012065887698799091``, ``-0.0``; the patterns must admit every such text."""
    assert re.fullmatch(PATTERNS["H_table_pixel"], json.dumps(h)), json.dumps(h)
    assert re.fullmatch(PATTERNS["tool_length"], json.dumps(tool)), json.dumps(tool)
    assert re.fullmatch(PATTERNS["gate"], json.dumps(h[0][:2]))


@pytest.mark.parametrize(
    ("schema", "good", "bad"),
    [
        ({"type": "number", "minimum": -10, "maximum": 10}, ["0", "-9.5", "3e-2"], ["10.5", "1e2"]),
        ({"type": "number", "exclusiveMinimum": 0, "maximum": 100}, ["0.5", "99"], ["0", "0.0"]),
        ({"anyOf": [{"type": "null"}, {"type": "number", "minimum": 0, "maximum": 10}]},
         ["null", "0"], ["-1", ""]),
        ({"type": "array", "items": {"type": "number", "minimum": 0, "maximum": 10},
          "minItems": 1, "maxItems": 2}, ["[1]", "[1, 2]"], ["[]", "[1,2,3]"]),
    ],
)  # fmt: skip
def test_json_text_pattern_matches_what_the_schema_admits(schema, good, bad):
    pattern = re.compile(json_text_pattern(schema))
    assert all(pattern.fullmatch(t) for t in good), good
    assert not any(pattern.fullmatch(t) for t in bad), bad


def test_enum_fields_are_their_json_spellings():
    """e.g. a ``planner`` choice ``Literal["rules", "llm"]``: the form text is ``"llm"``."""
    pattern = re.compile(json_text_pattern({"type": "string", "enum": ["rules", "llm"]}))
    assert pattern.fullmatch('"llm"') and pattern.fullmatch('"rules"')
    assert not any(pattern.fullmatch(t) for t in ("llm", '"LLM"', '"rules|llm"', ""))
    assert re.fullmatch(json_text_pattern({"const": 3}), "3")


def test_unsupported_field_schemas_fail_loudly():
    with pytest.raises(ValueError):
        json_text_pattern({"type": "string"})
    with pytest.raises(ValueError):
        json_text_pattern({"type": "array", "items": {"type": "null"}})  # no maxItems
