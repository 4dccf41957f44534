"""``GET /healthz`` (liveness), ``GET /readyz`` (readiness) and ``GET /metrics``."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse, PlainTextResponse

from service.deps import get_metrics
from service.metrics import PROMETHEUS_MEDIA_TYPE, Metrics
from service.schemas import Health, Readiness

router = APIRouter(tags=["health"])
metrics_router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health)
async def healthz() -> Health:
    """Liveness: the event loop answers. Never touches the worker pool."""
    return Health(status="ok")


@router.get(
    "/readyz",
    response_model=Readiness,
    responses={503: {"model": Readiness, "description": "not ready (see checks)"}},
)
async def readyz(request: Request) -> JSONResponse:
    """Readiness: the worker pool is running and has room for another job."""
    pool = getattr(request.app.state, "pool", None)
    checks = {
        "worker_pool": "ok" if pool is not None and not pool.closed else "not running",
        "queue": "ok"
        if pool is not None and pool.in_flight < pool.capacity
        else "full or not running",
        "evaluations": "ok"
        if getattr(request.app.state, "engine", None) is not None
        else "not available",
    }
    ready = checks["worker_pool"] == "ok" and checks["queue"] == "ok"
    body = Readiness(status="ready" if ready else "not ready", checks=checks)
    return JSONResponse(body.model_dump(), status_code=200 if ready else 503)


@metrics_router.get(
    "/metrics",
    response_class=PlainTextResponse,
    responses={200: {"content": {PROMETHEUS_MEDIA_TYPE: {"schema": {"type": "string"}}}}},
)
async def metrics(registry: Metrics = Depends(get_metrics)) -> PlainTextResponse:
    """Prometheus text exposition of request counts, latencies and pool gauges."""
    return PlainTextResponse(registry.render(), media_type=PROMETHEUS_MEDIA_TYPE)
