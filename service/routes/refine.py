"""``POST /v1/refine``: MPC refinement of a waypoint path (the paper's Sec. IV-C).

Each worker thread keeps its own ``MPCRefiner`` per problem shape (horizon, tool length,
wall slots): CasADi solvers are built once and reused, never shared between threads. The
outer deadline turns a solve that overruns into ``status: "timeout"``.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from fastapi import APIRouter, Depends

from service.deps import get_pool, get_settings
from service.errors import NotAvailableError
from service.planner_access import require
from service.schemas import MAX_WALLS, RefinedOut, RefineRequest, refined_out, timeout_refined
from service.settings import ServiceSettings
from service.workers import JobTimeout, WorkerPool

logger = logging.getLogger(__name__)
router = APIRouter(tags=["refine"])

#: The horizon of requests that do not give one (the spec's default).
DEFAULT_HORIZON = 50


def thread_refiner(
    pool: WorkerPool,
    settings: ServiceSettings,
    horizon: int,
    tool_length_m: float | None = None,
) -> Any:
    """The calling worker thread's ``MPCRefiner`` for this horizon and tool (built once;
    the refiner sizes its problems to the wall count itself)."""
    mpc = require("planner.mpc")
    overrides: dict[str, Any] = {
        "horizon": horizon,
        "max_walls": MAX_WALLS,
        "deadline_s": settings.mpc_deadline_s,
    }
    if tool_length_m is not None:
        overrides["tool_length_m"] = tool_length_m
    key = ("mpc", tuple(sorted(overrides.items())))
    return pool.thread_local(key, lambda: mpc.MPCRefiner(mpc.MPCSettings(**overrides)))


def warm_up_refiner(pool: WorkerPool, settings: ServiceSettings) -> None:
    """Build the calling worker thread's refiner for the default request shape.

    A missing ``planner.mpc`` is not an error here (the routes answer 503 then).
    """
    try:
        thread_refiner(pool, settings, DEFAULT_HORIZON).warm_up()
    except NotAvailableError as exc:
        logger.warning("MPC warm-up skipped: %s", exc.detail)


def _refine_job(req: RefineRequest, pool: WorkerPool, settings: ServiceSettings) -> RefinedOut:
    refiner = thread_refiner(pool, settings, req.horizon)
    walls = np.array(req.walls, dtype=float).reshape(-1, 2, 2)
    result = refiner.refine(
        np.array(req.waypoints, dtype=float),
        np.array(req.start, dtype=float),
        walls,
        clearance_m=req.clearance,
    )
    return refined_out(result)


@router.post("/v1/refine", response_model=RefinedOut)
async def refine(
    req: RefineRequest,
    settings: ServiceSettings = Depends(get_settings),
    pool: WorkerPool = Depends(get_pool),
) -> RefinedOut:
    """Refine ``waypoints`` from ``start`` [x, y, theta] past ``walls`` keeping ``clearance``.

    ``status`` is ``optimal``, ``infeasible`` (no safe trajectory; states are the unrefined
    path when ``fallback``), or ``timeout`` (the solver's or the service's deadline passed;
    then ``states`` may be empty).
    """
    try:
        return await pool.run(_refine_job, req, pool, settings, timeout_s=settings.solve_deadline_s)
    except JobTimeout:
        return timeout_refined(settings.solve_deadline_s)
