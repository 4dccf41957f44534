"""Property-based fuzz of the whole OpenAPI document (schemathesis, in-process ASGI).

Every built-in check runs. One setting differs from the defaults, on purpose:
``positive_data_acceptance`` also accepts 415 and 422 for schema-valid requests, because
some rules cannot be written in JSON Schema: an uploaded ``format: binary`` file must
really be a PNG/JPEG with particles in it, a polygon must enclose an area, and waypoints
must not all sit at the start. Those answers are still checked to be problem+json matching
the declared ``Problem`` schema.
"""

from __future__ import annotations

import importlib.util
import warnings

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.config import SchemathesisConfig

from service.app import create_app
from service.settings import ServiceSettings

warnings.filterwarnings("ignore", message=".*httpx2.*")

CONFIG = SchemathesisConfig.from_str(
    """
[checks.positive_data_acceptance]
expected-statuses = ["2xx", "415", "422"]
"""
)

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
    case.call_and_validate()
