"""``POST /v1/plan``: scene -> action (herd/push), candidates and the refined trajectory."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request

from service.deps import get_pool, get_settings
from service.errors import NotAvailableError
from service.schemas import PlanResponse
from service.settings import ServiceSettings
from service.workers import WorkerPool

router = APIRouter(tags=["plan"])


@router.post("/v1/plan", response_model=PlanResponse)
async def plan(
    request: Request,
    settings: ServiceSettings = Depends(get_settings),
    pool: WorkerPool = Depends(get_pool),
) -> PlanResponse:
    """Not wired yet."""
    raise NotAvailableError("planning is not available yet")
