"""Shared helpers of the batch-engine tests: a store path and engines that always stop."""

from __future__ import annotations

import pytest

from twin.batch import EvaluationEngine


@pytest.fixture
def store_path(tmp_path):
    return tmp_path / "jobs.sqlite"


@pytest.fixture
def make_engine(store_path):
    """Factory of engines on the test's store (short lease, fast polling); all stopped after."""
    engines = []

    def make(**kw):
        kw.setdefault("workers", 1)
        kw.setdefault("lease_s", 30.0)
        kw.setdefault("poll_s", 0.05)
        engine = EvaluationEngine(kw.pop("store", store_path), **kw)
        engines.append(engine)
        return engine

    yield make
    for e in engines:
        e.stop(timeout_s=5)
