"""FastAPI dependencies reaching the resources built in the app's lifespan.

Routes never touch ``app.state`` directly; tests swap any of these with
``app.dependency_overrides[get_pool] = ...``.
"""

from __future__ import annotations

from typing import Any

from fastapi import Request

from service.errors import NotAvailableError
from service.metrics import Metrics
from service.quotas import RolloutQuota
from service.settings import ServiceSettings
from service.workers import WorkerPool


def get_settings(request: Request) -> ServiceSettings:
    """The settings the app was created with."""
    return request.app.state.settings


def get_metrics(request: Request) -> Metrics:
    """The app's metrics registry."""
    return request.app.state.metrics


def get_pool(request: Request) -> WorkerPool:
    """The worker pool (created in the lifespan).

    Raises:
        NotAvailableError: the lifespan has not run (the app is not started).
    """
    pool = getattr(request.app.state, "pool", None)
    if pool is None:
        raise NotAvailableError("the worker pool is not running (the app was not started)")
    return pool


def get_engine(request: Request) -> Any:
    """The evaluation engine (``twin.batch.EvaluationEngine``) started in the lifespan.

    Raises:
        NotAvailableError: the engine could not be created (twin extra missing).
    """
    engine = getattr(request.app.state, "engine", None)
    if engine is None:
        reason = getattr(request.app.state, "engine_error", "not started")
        raise NotAvailableError(f"evaluations are not available: {reason}")
    return engine


def get_quota(request: Request) -> RolloutQuota:
    """The per-client rollout quota of ``/v1/evaluations``."""
    return request.app.state.quota
