"""Property-based fuzz of the whole OpenAPI document (schemathesis, in-process ASGI).

Every built-in check runs with its default settings, except that the built-in
``positive_data_acceptance`` (schema-valid data must get 2xx, 3xx, 401, 403, 404, 409 or
429; a 5xx fails ``not_a_server_error`` on its own) is replaced by ``documented_rejections``
(``schemathesis_rules.py``): a 415 or 422 for schema-valid data passes only when the served
document lists it for that operation (``x-rejections``: the rules JSON Schema cannot state,
``service/rules.py``); anything else is a failure.
"""

from __future__ import annotations

import importlib.util
import sys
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

_RULES_PATH = Path(__file__).with_name("schemathesis_rules.py")
_spec = importlib.util.spec_from_file_location("schemathesis_rules", _RULES_PATH)
assert _spec is not None and _spec.loader is not None
rules = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("schemathesis_rules", rules)
_spec.loader.exec_module(rules)
documented_rejections = rules.documented_rejections

CONFIG = SchemathesisConfig.from_str(
    """
[checks.positive_data_acceptance]
expected-statuses = ["2xx", "3xx", "401", "403", "404", "409", "429", "5xx"]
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
