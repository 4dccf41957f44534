"""A schemathesis check: ``positive_data_acceptance``, except the rejections the served
OpenAPI document itself lists (each operation's ``x-rejections``: status, problem type,
a detail fragment). Nothing here names a route or a rule: the document is the one source.

Used by ``test_schemathesis.py`` (in-process) and, as a hooks module, by the CLI run
against ``sheepdog serve``::

    PYTHONPATH=tests/service SCHEMATHESIS_HOOKS=schemathesis_rules \\
        schemathesis run http://127.0.0.1:PORT/openapi.json --checks all \\
        --exclude-checks positive_data_acceptance,use_after_free
"""

from __future__ import annotations

import schemathesis
from schemathesis.specs.openapi.checks import positive_data_acceptance

# No real images are registered for the multipart ``image`` part: with a registered media
# type strategy, schemathesis 4.32's coverage phase sends the other required fields empty
# ("Multipart body with custom encoding", seen as gate=''), a request the schema refuses.
# Its own 1x1 samples reach the documented 8x8 rule instead; test_routes covers real images.


def documented(case, response) -> bool:  # noqa: ANN001 - schemathesis objects
    """The answer is a problem+json whose status, type and detail match a listed rule."""
    if response.status_code not in (415, 422):
        return False
    content_type = response.headers.get("content-type") or [""]
    content_type = content_type[0] if isinstance(content_type, list) else content_type
    if not content_type.startswith("application/problem+json"):
        return False
    problem = response.json()
    rules = case.operation.definition.raw.get("x-rejections", ())
    return any(
        response.status_code == rule["status"]
        and problem.get("type") == rule["type"]
        and rule["detail"] in problem.get("detail", "")
        for rule in rules
    )


@schemathesis.check
def documented_rejections(ctx, response, case):  # noqa: ANN001
    """``positive_data_acceptance`` for schema-valid data, with the documented rules."""
    positive = case.meta is not None and case.meta.generation.mode.is_positive
    if positive and documented(case, response):
        return None
    return positive_data_acceptance(ctx, response, case)
