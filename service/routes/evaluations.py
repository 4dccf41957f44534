"""``/v1/evaluations``: batch evaluations in the twin, run by ``twin.batch.EvaluationEngine``.

The engine (its SQLite job store and worker processes) is started in the app's lifespan
when the twin extra is installed; otherwise these routes answer 503 ``not-available``.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import APIRouter, Depends
from fastapi.responses import JSONResponse

from service.deps import get_engine
from service.errors import InvalidRequestError, NotFoundError
from service.schemas import EvaluationCreated, EvaluationRequest, EvaluationStatus
from service.settings import ServiceSettings

logger = logging.getLogger(__name__)
router = APIRouter(tags=["evaluations"])


def start_engine(settings: ServiceSettings) -> tuple[Any, str]:
    """Create and start the evaluation engine; ``(None, reason)`` when it cannot run."""
    if not settings.evaluations:
        return None, "disabled by configuration (SHEEPDOG_EVALUATIONS=false)"
    try:
        from twin.batch import EvaluationEngine
    except ImportError as exc:
        return None, f"twin.batch is not available: {exc}"
    try:
        kwargs: dict[str, Any] = {"workers": settings.evaluation_workers}
        if settings.evaluations_db is not None:
            kwargs["db_path"] = settings.evaluations_db
        engine = EvaluationEngine(**kwargs)
        engine.start()
    except Exception as exc:  # noqa: BLE001 - any failure leaves the feature unavailable
        logger.warning("evaluation engine not started: %s", exc)
        return None, f"the evaluation engine failed to start: {exc}"
    return engine, ""


def stop_engine(engine: Any) -> None:
    """Stop the engine started by :func:`start_engine` (no-op for None)."""
    if engine is not None:
        engine.stop()


@router.post("/v1/evaluations", status_code=202, response_model=EvaluationCreated)
def create_evaluation(req: EvaluationRequest, engine: Any = Depends(get_engine)) -> JSONResponse:
    """Queue seeds ``[a, b)`` x ``strategies``; answers 202 with the job id."""
    raise InvalidRequestError("not wired yet")


@router.get("/v1/evaluations/{id}", response_model=EvaluationStatus)
def get_evaluation(id: str, engine: Any = Depends(get_engine)) -> EvaluationStatus:
    """Status, progress and (when finished or partial) results of one job."""
    raise NotFoundError(f"no evaluation {id!r}")


@router.delete("/v1/evaluations/{id}", response_model=EvaluationStatus)
def cancel_evaluation(id: str, engine: Any = Depends(get_engine)) -> EvaluationStatus:
    """Cancel a job; finished rollouts stay in its results."""
    raise NotFoundError(f"no evaluation {id!r}")
