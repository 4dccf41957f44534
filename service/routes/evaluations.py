"""``/v1/evaluations``: batch evaluations in the twin, run by ``twin.batch.EvaluationEngine``.

The engine (its SQLite job store and worker processes) is started in the app's lifespan
when the twin extra is installed; otherwise these routes answer 503 ``not-available``.
Jobs live in the store, so they survive a restart of the service. The rollout function is
fixed by the service's settings (``SHEEPDOG_EVALUATION_TASK``), never by the client.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Depends, Request
from fastapi import Path as PathParam

from service.deps import get_engine, get_quota, get_settings
from service.errors import ConflictError, InvalidRequestError, NotFoundError
from service.quotas import RolloutQuota
from service.schemas import EvaluationCreated, EvaluationRequest, EvaluationStatus, Progress
from service.settings import ServiceSettings

logger = logging.getLogger(__name__)
router = APIRouter(tags=["evaluations"])

JobId = PathParam(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$", description="job id")


def default_store_path() -> Path:
    """``$XDG_STATE_HOME/sheepdog/evaluations.sqlite`` (``~/.local/state`` by default)."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "sheepdog" / "evaluations.sqlite"


def start_engine(settings: ServiceSettings) -> tuple[Any, str]:
    """Create and start the evaluation engine; ``(None, reason)`` when it cannot run.

    Blocking (spawns worker processes): call it off the event loop.
    """
    if not settings.evaluations:
        return None, "disabled by configuration (SHEEPDOG_EVALUATIONS=false)"
    try:
        from twin.batch import EvaluationEngine
    except ImportError as exc:
        return None, f"twin.batch is not available: {exc}"
    path = Path(settings.evaluations_db) if settings.evaluations_db else default_store_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        engine = EvaluationEngine(path, workers=settings.evaluation_workers)
        engine.start()
    except Exception as exc:  # noqa: BLE001 - any failure leaves the feature unavailable
        logger.warning("evaluation engine not started: %s", exc)
        return None, f"the evaluation engine failed to start: {exc}"
    logger.info("evaluation engine started on %s", path)
    return engine, ""


def stop_engine(engine: Any) -> None:
    """Stop the engine started by :func:`start_engine` (no-op for None)."""
    if engine is not None:
        engine.stop()


def status_out(st: Any) -> EvaluationStatus:
    """From ``twin.batch.JobStatus``."""
    return EvaluationStatus(
        id=st.id,
        status=st.status,
        progress=Progress(done=st.done, total=st.total),
        results=st.results,
        failed=st.failed,
        running=st.running,
        rollouts_per_s=st.rollouts_per_s,
        eta_s=st.eta_s,
    )


def _status(engine: Any, job_id: str, cancel: bool = False) -> EvaluationStatus:
    from twin.batch import JobNotFound

    try:
        return status_out(engine.cancel(job_id) if cancel else engine.status(job_id))
    except JobNotFound:
        raise NotFoundError(f"no evaluation with id {job_id!r}") from None


def client_name(request: Request) -> str:
    """The client a quota is kept for: its network address."""
    return request.client.host if request.client is not None else "unknown"


@router.post("/v1/evaluations", status_code=202, response_model=EvaluationCreated)
def create_evaluation(
    req: EvaluationRequest,
    request: Request,
    settings: ServiceSettings = Depends(get_settings),
    quota: RolloutQuota = Depends(get_quota),
) -> EvaluationCreated:
    """Queue seeds ``[a, b)`` x ``strategies``, particle counts drawn from ``[min, max]``.

    Answers 202 with the job id; poll ``GET /v1/evaluations/{id}``. The same
    ``idempotency_key`` returns the job first created with it. 422: ``a >= b``,
    ``min > max``, a repeated strategy, or more than ``max_rollouts_per_job`` rollouts
    (seeds x strategies). 429 with ``Retry-After``: the client's queued and running
    rollouts plus this job's would pass ``max_queued_rollouts_per_client``.
    """
    engine = get_engine(request)  # after the body's validation: a bad request is 422 anyway
    from twin.batch import InvalidJobSpec, JobConflict, JobSpec

    if req.rollouts > settings.max_rollouts_per_job:
        raise InvalidRequestError(
            f"the job has {req.rollouts} rollouts (seeds x strategies); at most "
            f"{settings.max_rollouts_per_job} are allowed per job: split it"
        )
    try:
        spec = JobSpec(
            seeds=req.seeds,
            strategies=tuple(req.strategies),
            particles=req.particles,
            idempotency_key=req.idempotency_key,
            task=settings.evaluation_task,
        )
        info = quota.submit(
            client_name(request),
            engine,
            req.rollouts,
            req.idempotency_key,
            lambda: engine.submit(spec),
            lambda job: job.id,
        )
    except InvalidJobSpec as exc:
        raise InvalidRequestError(str(exc)) from None
    except JobConflict as exc:
        raise ConflictError(str(exc)) from None
    return EvaluationCreated(id=info.id, status=info.status)


@router.get("/v1/evaluations/{id}", response_model=EvaluationStatus)
def get_evaluation(id: str = JobId, engine: Any = Depends(get_engine)) -> EvaluationStatus:
    """Status, progress and (once finished) results ``{"episodes", "aggregates"}``."""
    return _status(engine, id)


@router.delete("/v1/evaluations/{id}", response_model=EvaluationStatus)
def cancel_evaluation(id: str = JobId, engine: Any = Depends(get_engine)) -> EvaluationStatus:
    """Cancel the job's unfinished rollouts; finished ones stay in its results."""
    return _status(engine, id, cancel=True)
