"""``create_app(settings) -> FastAPI``: the planning service.

Middleware (outermost first): request metrics, body-size limit. Resources built in the
lifespan: the worker pool (CPU-heavy jobs, one MPC solver per worker thread) and, when the
twin extra is installed, the evaluation engine. Routes reach them through
:mod:`service.deps`, so tests replace them with ``app.dependency_overrides``.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import Depends, FastAPI

from service.auth import require_api_key
from service.docs import install_docs
from service.errors import install_handlers
from service.form_fields import form_patterns
from service.limits import BodySizeLimit
from service.metrics import Metrics, MetricsMiddleware
from service.openapi import install_openapi
from service.quotas import RolloutQuota
from service.routes import analyze, cohesion, evaluations, health, plan, refine
from service.routes.refine import warm_up_refiner
from service.schemas import (
    AnalyzeRequest,
    ImageOptions,
    PlanImageOptions,
    PlanRequest,
)
from service.settings import ServiceSettings
from service.workers import WorkerPool

logger = logging.getLogger(__name__)

_BODY = (400, 413, 415, 422)


def create_app(settings: ServiceSettings | None = None) -> FastAPI:
    """Build the FastAPI application.

    Args:
        settings: the configuration; default: read from ``SHEEPDOG_*`` environment variables.
    """
    settings = settings if settings is not None else ServiceSettings()
    metrics = Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        pool = WorkerPool(settings.workers, settings.queue_limit)
        app.state.pool = pool
        metrics.gauge("jobs_in_flight", "Planning jobs running or queued.", lambda: pool.in_flight)
        metrics.gauge("jobs_running", "Planning jobs executing on a worker.", lambda: pool.running)
        metrics.gauge(
            "job_timeouts", "Jobs past the outer deadline (cumulative).", lambda: pool.timeouts
        )
        if settings.warm_up:
            await asyncio.to_thread(
                pool.run_on_every_thread, lambda: warm_up_refiner(pool, settings)
            )
        app.state.engine, app.state.engine_error = await asyncio.to_thread(
            evaluations.start_engine, settings
        )
        try:
            yield
        finally:
            pool.shutdown()
            app.state.pool = None
            await asyncio.to_thread(evaluations.stop_engine, app.state.engine)
            app.state.engine = None

    app = FastAPI(
        title="Sheepdog planning service",
        version="0.1.0",
        description=(
            "Contours, cohesion, candidate and MPC-refined trajectories for herding particles "
            "through a gate. SI units, table frame. Errors are RFC 9457 problem+json."
        ),
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.pool = None
    app.state.engine = None
    app.state.engine_error = "not started"
    app.state.quota = RolloutQuota(settings.max_queued_rollouts_per_client, settings.retry_after_s)
    install_handlers(app)
    install_docs(app)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(MetricsMiddleware, metrics=metrics)

    protected: list[Any] = [Depends(require_api_key)] if settings.api_key is not None else []
    app.include_router(health.router)
    app.include_router(health.metrics_router, dependencies=protected)
    for module in (analyze, cohesion, plan, refine, evaluations):
        app.include_router(module.router, dependencies=protected)

    auth = (401,) if protected else ()
    codes: dict[tuple[str, str], tuple[int, ...]] = {
        ("GET", "/metrics"): auth,
        ("POST", "/v1/analyze"): (*_BODY, *auth, 503),
        ("POST", "/v1/analyze:batch"): (*_BODY, *auth, 503),
        ("POST", "/v1/cohesion"): (*_BODY, *auth),
        ("POST", "/v1/plan"): (*_BODY, *auth, 503),
        ("POST", "/v1/refine"): (*_BODY, *auth, 503),
        ("POST", "/v1/evaluations"): (*_BODY, *auth, 409, 429, 503),
        ("GET", "/v1/evaluations/{id}"): (*auth, 404, 422, 503),
        ("DELETE", "/v1/evaluations/{id}"): (*auth, 404, 422, 503),
    }
    for form_model in (ImageOptions, PlanImageOptions):
        form_patterns(form_model)  # a field without a JSON-text pattern fails here, loudly
    install_openapi(
        app,
        {
            "/v1/analyze": (AnalyzeRequest, ImageOptions),
            "/v1/plan": (PlanRequest, PlanImageOptions),
        },
        codes,
    )
    return app
