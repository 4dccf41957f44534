"""Property-based fuzz of the whole OpenAPI document (schemathesis, in-process ASGI).

Every built-in check runs. One setting differs from the defaults, on purpose:
``positive_data_acceptance`` also accepts 415 and 422 (besides its defaults: 2xx, 3xx,
401, 403, 404, 409, 429; any 5xx still fails ``not_a_server_error``) for schema-valid
requests, because some rules cannot be written in JSON Schema: an uploaded
``format: binary`` file must really be a PNG/JPEG with particles in it, a polygon must
enclose an area, and waypoints must not all sit at the start. Those answers are still
checked to be problem+json matching the declared ``Problem`` schema.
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

from service.app import create_app
from service.settings import ServiceSettings

warnings.filterwarnings("ignore", message=".*httpx2.*")

CONFIG = SchemathesisConfig.from_str(
    """
[checks.positive_data_acceptance]
expected-statuses = ["2xx", "3xx", "401", "403", "404", "409", "415", "422", "429", "5xx"]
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
    case.call_and_validate()
