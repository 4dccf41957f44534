"""Test-wide settings: under CI (``CI`` set, as .ci/run runs) hypothesis draws the same
examples every run, so a red CI is reproducible and never depends on chance; locally it
explores new examples each run (and keeps the failures it finds in .hypothesis/)."""

import os

import pytest
from hypothesis import settings

SPEC_REPORT_FIELDS = (
    "seed",
    "strategy",
    "particles_total",
    "particles_in_box",
    "success",
    "actions",
    "sim_time_s",
    "wall_time_s",
    "cohesion",
    "clusters_max",
    "cohesion_trace",
    "action_trace",
)
"""The fields every report.json / eval row has, copied from ../shared/spec/README.md."""

# no deadline anywhere: tests never assert wall-clock times, and a slow example on a
# loaded 2-core machine must not fail a run
settings.register_profile("local", deadline=None)
settings.register_profile("ci", derandomize=True, database=None, print_blob=True, deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "local")


@pytest.fixture
def spec_report_fields() -> tuple[str, ...]:
    """The spec's report row fields (see ``SPEC_REPORT_FIELDS``)."""
    return SPEC_REPORT_FIELDS
