"""Service settings, read from ``SHEEPDOG_*`` environment variables (pydantic-settings)."""

from __future__ import annotations

import ipaddress
import math

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from service import DEFAULT_MAX_IMAGE_PIXELS


class ServiceSettings(BaseSettings):
    """Configuration of one service instance.

    Every field can be set from the environment as ``SHEEPDOG_<NAME>`` (for example
    ``SHEEPDOG_API_KEY``, ``SHEEPDOG_WORKERS=4``, ``SHEEPDOG_H_TABLE_PIXEL='[[...],...]'``).

    Attributes:
        host: address uvicorn binds; anything but a loopback address needs ``api_key``.
        port: TCP port.
        api_key: when set, every ``/v1`` route and ``/metrics`` need ``Authorization: Bearer``.
        max_body_bytes: request bodies above this answer 413 (plain and chunked).
        max_image_pixels: width x height cap checked from the image header before decoding.
        workers: threads of the CPU worker pool (image decoding, scenes, MPC solves).
        queue_limit: jobs allowed to wait for a worker; more answer 503 (overloaded).
        solve_deadline_s: outer deadline of one planning job, enforced by the service; past
            it the answer carries ``status: "timeout"`` (refine/plan) or a 503 problem
            (analyze). The first job of a worker thread also builds its solver.
        mpc_deadline_s: the MPC refiner's own deadline per solve (``MPCSettings.deadline_s``).
        H_table_pixel: optional 3x3 homography pixels -> table plane (metres); when set,
            image results come back in the table frame.
        gil_switch_interval_s: ``sys.setswitchinterval`` applied by ``sheepdog serve``: how
            soon a worker thread holding the GIL yields to the event loop (Python's default
            is 5 ms), which bounds /healthz latency while solves run.
        opencv_threads: ``cv2.setNumThreads`` applied by ``sheepdog serve``; the worker
            pool already runs jobs in parallel, and OpenCV's own threads on top of it
            oversubscribe the cores (0 keeps OpenCV's default).
        warm_up: build each worker thread's default MPC solver before serving (about 1-3 s
            per thread) so the first planning request does not pay for it.
        evaluations: start the evaluation engine (worker processes) with the app.
        evaluations_db: SQLite file of the evaluation job store (None:
            ``$XDG_STATE_HOME/sheepdog/evaluations.sqlite``).
        evaluation_workers: worker processes of the evaluation engine.
        evaluation_task: ``module:function`` of the rollout each evaluation task runs.
        max_rollouts_per_job: largest evaluation job (seeds x strategies rollouts); a
            larger one answers 422.
        max_queued_rollouts_per_client: rollouts one client (by address) may have queued
            or running over all its unfinished jobs; a job past it answers 429 with
            ``Retry-After``.
        retry_after_s: the ``Retry-After`` of that 429 when no job of the client has an
            estimated time to finish yet.
    """

    model_config = SettingsConfigDict(env_prefix="SHEEPDOG_", frozen=True, extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    api_key: SecretStr | None = None
    max_body_bytes: int = Field(default=8 * 1024 * 1024, ge=1024)
    max_image_pixels: int = Field(default=DEFAULT_MAX_IMAGE_PIXELS, ge=64 * 64)
    workers: int = Field(default=2, ge=1, le=64)
    queue_limit: int = Field(default=64, ge=0, le=10_000)
    solve_deadline_s: float = Field(default=10.0, gt=0.0, le=600.0)
    mpc_deadline_s: float = Field(default=2.0, gt=0.0, le=600.0)
    H_table_pixel: (
        tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
        | None
    ) = None
    gil_switch_interval_s: float = Field(default=0.001, gt=0.0, le=0.1)
    opencv_threads: int = Field(default=1, ge=0, le=64)
    warm_up: bool = True
    evaluations: bool = True
    evaluations_db: str | None = None
    evaluation_workers: int = Field(default=1, ge=1, le=64)
    evaluation_task: str = "twin.rollout:run_episode"
    max_rollouts_per_job: int = Field(default=10_000, ge=1, le=200_000)
    max_queued_rollouts_per_client: int = Field(default=20_000, ge=1, le=10_000_000)
    retry_after_s: int = Field(default=30, ge=1, le=3600)

    @field_validator("api_key")
    @classmethod
    def _non_empty_key(cls, v: SecretStr | None) -> SecretStr | None:
        if v is not None and not v.get_secret_value():
            return None
        return v

    @field_validator("H_table_pixel")
    @classmethod
    def _finite_homography(cls, v: tuple | None) -> tuple | None:
        if v is not None and not all(math.isfinite(x) for row in v for x in row):
            raise ValueError("H_table_pixel must hold 9 finite numbers")
        return v

    @property
    def is_loopback(self) -> bool:
        """True when ``host`` is a loopback address (or ``localhost``)."""
        return is_loopback_host(self.host)

    def check_bind(self) -> None:
        """Refuse a non-loopback bind without an API key.

        Raises:
            ValueError: ``host`` is not loopback and no ``api_key`` is configured.
        """
        if not self.is_loopback and self.api_key is None:
            raise ValueError(
                f"refusing to bind {self.host!r} without an API key: set SHEEPDOG_API_KEY "
                "or bind 127.0.0.1"
            )


def is_loopback_host(host: str) -> bool:
    """True for ``localhost`` and loopback IPv4/IPv6 literals (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False
