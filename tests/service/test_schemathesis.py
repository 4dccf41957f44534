"""Property-based fuzz of the whole OpenAPI document (schemathesis, in-process ASGI).

Every built-in check runs with its default settings, except that the built-in
``positive_data_acceptance`` (schema-valid data must get 2xx, 3xx, 401, 403, 404, 409 or
429; a 5xx fails ``not_a_server_error`` on its own) is wrapped by ``documented_rejections``:
a 415 or 422 for schema-valid data passes only when it is one of the rules below, which JSON
Schema cannot state, and only on the route the rule belongs to; anything else is a failure.

* multipart ``image`` (``format: binary``): the bytes must really be a PNG/JPEG (415
  ``unsupported-media-type``), decodable and at least 8x8 (422 ``invalid-image`` /
  ``invalid-input`` "image ..."), and show particles (422 ``no-particles-found``);
* multipart option fields hold JSON text (422 ``invalid-request`` "form field ...", or a
  ``validation-error`` on that field): the form schema can only type them as strings;
* ``/v1/cohesion``: the polygon must enclose an area (422 ``degenerate-contour``);
* ``/v1/refine``: the waypoints must not all sit at the start (422 ``invalid-input``);
* ``/v1/plan``: the gate must not lie inside the main group (422 ``gate-inside-group``),
  and an image needs a homography to plan in the table frame (422 ``invalid-request``);
  ``"planner": "llm"`` needs an LLM in the server's settings (422 ``invalid-request``);
* ``/v1/plan``, ``/v1/refine``: a wall's two ends must differ (422 ``invalid-input``);
* ``/v1/evaluations``: ``seeds`` [a, b] with a < b, ``particles`` [min, max] with
  min <= max, at most 200000 rollouts in all (422 ``invalid-request``);
* a particle scene must span fewer than 4096 particle radii, else its raster is coarser
  than a particle (422 ``invalid-input`` / ``invalid-scene`` "radius_px ...");
* an integer written with a fraction part (``5.0``): JSON Schema's ``integer`` admits it,
  the service's strict integers refuse it (422 ``validation-error``, ``int_type``).
"""

from __future__ import annotations

import importlib.util
import tempfile
import warnings
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.config import SchemathesisConfig
from schemathesis.specs.openapi.checks import positive_data_acceptance

from service.app import create_app
from service.settings import ServiceSettings

warnings.filterwarnings("ignore", message=".*httpx2.*")

CONFIG = SchemathesisConfig.from_str(
    """
[checks.positive_data_acceptance]
expected-statuses = ["2xx", "3xx", "401", "403", "404", "409", "429", "5xx"]
"""
)

MULTIPART_RULES = (
    (415, "unsupported-media-type", ""),
    (422, "invalid-image", ""),
    (422, "invalid-input", "image "),
    (422, "no-particles-found", ""),
    (422, "invalid-request", "form field "),
)
ROUTE_RULES: dict[str, tuple[tuple[int, str, str], ...]] = {
    "/v1/cohesion": ((422, "degenerate-contour", ""),),
    "/v1/refine": (
        (422, "invalid-input", "waypoints coincide with the start"),
        (422, "invalid-input", "every wall needs a length"),
    ),
    "/v1/plan": (
        (422, "gate-inside-group", ""),
        (422, "invalid-input", "every wall needs a length"),
        (422, "invalid-request", "planning needs the table frame"),
        (422, "invalid-request", 'planner "llm" is not configured'),
        (422, "invalid-input", "radius_px must be at least 1 pixel"),
    ),
    "/v1/analyze": ((422, "invalid-input", "radius_px must be at least 1 pixel"),),
    "/v1/analyze:batch": ((422, "invalid-scene", ""),),
    "/v1/evaluations": (
        (422, "invalid-request", "seeds must be [a, b] with 0 <= a < b"),
        (422, "invalid-request", "particles must be [min, max] with 1 <= min <= max"),
        (422, "invalid-request", "rollouts; at most"),  # seeds x strategies is capped
    ),
}


def _at(body: object, loc: list[object]) -> object:
    for key in loc:
        try:
            body = body[key]  # type: ignore[index]
        except (KeyError, IndexError, TypeError):
            return None
    return body


def _schema_blind_errors_only(case, problem: dict) -> bool:
    """Every validation error is a strict int refusing an integral float, or (multipart) a
    form field whose JSON text the form schema could only type as a string."""

    def blind(e: dict) -> bool:
        loc = e["loc"][e["loc"][:1] == ["body"] :]  # JSON errors sit under "body", form not
        value = _at(case.body, loc)
        if e["type"] == "int_type" and isinstance(value, float) and value.is_integer():
            return True
        return case.media_type == "multipart/form-data" and isinstance(_at(case.body, loc[:1]), str)

    errors = problem.get("errors") or []
    return bool(errors) and all(blind(e) for e in errors)


def _documented(case, response) -> bool:
    if response.status_code not in (415, 422):
        return False
    content_type = (response.headers.get("content-type") or [""])[0]  # schemathesis: lists
    if not content_type.startswith("application/problem+json"):
        return False
    problem = response.json()
    slug = problem.get("type", "").rsplit(":", 1)[-1]
    detail = problem.get("detail", "")
    if slug == "validation-error":
        return _schema_blind_errors_only(case, problem)
    if slug == "invalid-scene" and "radius_px must be at least 1 pixel" not in detail:
        return False
    rules = ROUTE_RULES.get(case.path, ())
    if case.media_type == "multipart/form-data":
        rules = rules + MULTIPART_RULES
    return any(
        response.status_code == status
        and slug == want
        and detail.startswith(prefix)
        or (response.status_code == status and slug == want and prefix and prefix in detail)
        for status, want, prefix in rules
    )


@schemathesis.check
def documented_rejections(ctx, response, case):
    """``positive_data_acceptance``, except for the documented rules (module docstring)."""
    positive = case.meta is not None and case.meta.generation.mode.is_positive
    if positive and _documented(case, response):
        return None
    return positive_data_acceptance(ctx, response, case)


APP = create_app(ServiceSettings(warm_up=False, evaluations=False, workers=2, solve_deadline_s=5.0))
schema = schemathesis.openapi.from_asgi("/openapi.json", APP, config=CONFIG)
# The evaluation engine spawns worker processes; its routes are fuzzed in test_evaluations.
schema = schema.exclude(path_regex="^/v1/evaluations")
if importlib.util.find_spec("planner.pipeline") is None:  # not built yet: answers 503
    schema = schema.exclude(path="/v1/plan")


@pytest.mark.slow
@schema.parametrize()
@settings(
    max_examples=15,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
def test_api_conforms_to_its_schema(case):
    case.call_and_validate(
        excluded_checks=[positive_data_acceptance], additional_checks=[documented_rejections]
    )


# The evaluation routes with the real engine (SQLite store in a temporary folder, one worker
# process) on the engine's fake rollout, so fuzzed jobs finish quickly.
_STORE = tempfile.TemporaryDirectory(prefix="sheepdog-st-")
EVAL_APP = create_app(
    ServiceSettings(
        warm_up=False,
        evaluations=True,
        evaluations_db=str(Path(_STORE.name) / "jobs.sqlite"),
        evaluation_workers=1,
        evaluation_task="twin.batch.testing:fake_rollout",
    )
)
eval_schema = schemathesis.openapi.from_asgi("/openapi.json", EVAL_APP, config=CONFIG).include(
    path_regex="^/v1/evaluations"
)


@pytest.mark.slow
@eval_schema.parametrize()
@settings(max_examples=10, deadline=None, suppress_health_check=list(HealthCheck))
def test_evaluations_conform_to_the_schema(case):
    case.call_and_validate(
        excluded_checks=[positive_data_acceptance], additional_checks=[documented_rejections]
    )
