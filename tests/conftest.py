"""Test-wide settings: under CI (``CI`` set, as .ci/run runs) hypothesis draws the same
examples every run, so a red CI is reproducible and never depends on chance; locally it
explores new examples each run (and keeps the failures it finds in .hypothesis/)."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
