"""``POST /v1/cohesion``: the spec's metric for an explicit polygon."""

from __future__ import annotations

from fastapi import APIRouter

from planner.cohesion import cohesion_from_polygon
from service.schemas import CohesionOut, CohesionRequest, cohesion_out

router = APIRouter(tags=["cohesion"])


@router.post("/v1/cohesion", response_model=CohesionOut)
def cohesion(req: CohesionRequest) -> CohesionOut:
    """Density, regularity and cohesiveness of ``contour`` with occupied area alpha.

    Cheap (O(n) numpy), so it runs in FastAPI's threadpool rather than the solver pool.
    """
    return cohesion_out(cohesion_from_polygon(req.contour, req.occupied_area))
