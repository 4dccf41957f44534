"""Pydantic models of the HTTP API (the spec's field names) and their planner conversions.

This module is the only place pydantic meets the planner: requests validate here (strict
finite floats — ``false`` is not ``0.0`` and NaN/Infinity are refused — and hard caps on
sizes), and the planner's frozen dataclasses are converted to response models here.
Units are SI; coordinates in the table frame unless a response says ``"frame": "pixel"``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, StrictInt, field_validator

from planner.workspace import PARTICLE_RANGE, Workspace

#: Hard caps, published in the OpenAPI schema.
MAX_PARTICLES = 2000

ParticleCount = Annotated[StrictInt, Field(ge=PARTICLE_RANGE[0], le=PARTICLE_RANGE[1])]
"""A scenario's particle count: ``planner.workspace.PARTICLE_RANGE`` (74..1000)."""
MAX_HARMONICS = 32
MIN_SAMPLES, MAX_SAMPLES = 8, 1024
MAX_CONTOUR_POINTS = 4096
MAX_WAYPOINTS = 256
MIN_HORIZON, MAX_HORIZON = 5, 200
MAX_WALLS = 64
MAX_FARTHEST_POINTS = 20
MAX_BATCH_SCENES = 64
#: Particle radius range, metres (a 10 um grain to a 1 m ball).
MIN_RADIUS_M, MAX_RADIUS_M = 1.0e-5, 1.0
#: Coordinates beyond this magnitude (metres, or pixels for image results) are refused.
MAX_COORD = 1.0e6


def _integral(value: Any) -> Any:
    """JSON Schema's ``integer`` admits ``5.0``: take an integral float as its int.

    Booleans, strings and fractional floats pass through and the strict int refuses them.
    """
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


#: With ``StrictInt``: an integer as JSON Schema defines it, ``5`` or ``5.0``, never
#: ``true``, ``"5"`` or ``5.5``. Place it after the bounds' ``Field``, or pydantic publishes
#: them as ``ge``/``le`` instead of ``minimum``/``maximum``.
Integral = BeforeValidator(_integral)


Float = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-MAX_COORD, le=MAX_COORD)]
PositiveFloat = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0.0, le=MAX_COORD)]
NonNegFloat = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0, le=MAX_COORD)]
Point = tuple[Float, Float]
Pose = tuple[Float, Float, Float]
Segment = tuple[Point, Point]
Harmonics = Annotated[StrictInt, Field(ge=1, le=MAX_HARMONICS), Integral]
Samples = Annotated[StrictInt, Field(ge=MIN_SAMPLES, le=MAX_SAMPLES), Integral]
Horizon = Annotated[StrictInt, Field(ge=MIN_HORIZON, le=MAX_HORIZON), Integral]
FarthestPoints = Annotated[StrictInt, Field(ge=1, le=MAX_FARTHEST_POINTS), Integral]
Homography = tuple[
    tuple[Float, Float, Float], tuple[Float, Float, Float], tuple[Float, Float, Float]
]

_STRICT = ConfigDict(extra="forbid", frozen=True)


class Problem(BaseModel):
    """RFC 9457 problem details (``application/problem+json``)."""

    type: str = Field(description="URI naming the kind of problem")
    title: str
    status: int
    detail: str
    instance: str | None = None
    errors: list[dict[str, Any]] | None = Field(
        default=None, description="validation errors: loc, msg, type"
    )


# ---------------------------------------------------------------- requests


class AnalyzeOptions(BaseModel):
    """Contour options shared by every scene request."""

    model_config = _STRICT
    harmonics: Harmonics = Field(default=5, description="Fourier harmonics N (n = -N..N)")
    samples: Samples = Field(default=64, description="contour points sampled per group")


class ParticlesScene(AnalyzeOptions):
    """A sim-state scene: particle centres (table frame, metres) and their radius."""

    particles: list[Point] = Field(
        min_length=3, max_length=MAX_PARTICLES, description="centres, table frame, metres"
    )
    particle_radius: Annotated[
        float, Field(strict=True, allow_inf_nan=False, ge=MIN_RADIUS_M, le=MAX_RADIUS_M)
    ] = Field(description="metres")


class AnalyzeRequest(ParticlesScene):
    """JSON form of ``POST /v1/analyze`` (the multipart form carries ``image`` instead)."""


class ImageOptions(AnalyzeOptions):
    """Form fields allowed next to a multipart ``image`` (each a JSON value)."""

    H_table_pixel: Homography | None = Field(
        default=None, description="3x3 homography pixels -> table (overrides the configured one)"
    )


class AnalyzeBatchRequest(AnalyzeOptions):
    """``POST /v1/analyze:batch``: many particle scenes with one set of options."""

    scenes: list[ParticlesScene] = Field(min_length=1, max_length=MAX_BATCH_SCENES)


class CohesionRequest(BaseModel):
    """``POST /v1/cohesion``: a closed contour (first point not repeated) and alpha."""

    model_config = _STRICT
    contour: list[Point] = Field(min_length=3, max_length=MAX_CONTOUR_POINTS)
    occupied_area: NonNegFloat = Field(description="area covered by particles, m^2")


class CellGeometry(BaseModel):
    """Gate, walls and tool of a planning request (table frame, metres)."""

    model_config = _STRICT
    gate: Point
    walls: list[Segment] = Field(default_factory=list, max_length=MAX_WALLS)
    tool_length: PositiveFloat | None = Field(default=None, description="T-tool crossbar, m")
    farthest_points: FarthestPoints = 5
    horizon: Horizon = 50
    start: Pose | None = Field(default=None, description="tool pose [x, y, theta]")


class PlanRequest(CellGeometry, ParticlesScene):
    """JSON form of ``POST /v1/plan`` (the multipart form carries ``image`` instead)."""


class PlanImageOptions(CellGeometry, ImageOptions):
    """Form fields allowed next to a multipart ``image`` on ``/v1/plan``."""


class RefineRequest(BaseModel):
    """``POST /v1/refine``: MPC-refine a waypoint path."""

    model_config = _STRICT
    waypoints: list[Point] = Field(min_length=2, max_length=MAX_WAYPOINTS)
    start: Pose
    walls: list[Segment] = Field(default_factory=list, max_length=MAX_WALLS)
    clearance: NonNegFloat | None = Field(default=None, description="metres")
    horizon: Horizon = 50


Strategy = Literal["herd", "direct", "mpc-direct", "landmark", "strombom"]


def _default_strategies() -> list[Strategy]:
    return ["herd"]


#: Largest seed a client may name (the engine's own bound is larger).
MAX_SEED = 2**31
Seed = Annotated[StrictInt, Field(ge=0, le=MAX_SEED), Integral]
#: Particle counts a scenario may have, the twin's own range (``planner.workspace``).
ParticleCount = Annotated[StrictInt, Field(ge=PARTICLE_RANGE[0], le=PARTICLE_RANGE[1]), Integral]


class EvaluationRequest(BaseModel):
    """``POST /v1/evaluations``: seeds ``[a, b)`` for each strategy.

    Checked at the door (422): ``0 <= a < b``; strategies known and distinct; particle
    counts ``[min, max]`` with ``min <= max``, both inside ``planner.workspace.PARTICLE_RANGE``
    (the counts the twin builds). The job's size (``(b - a) x strategies`` rollouts) is
    capped by the route from the service settings.
    """

    model_config = _STRICT
    idempotency_key: str | None = Field(default=None, min_length=1, max_length=200)
    seeds: tuple[Seed, Seed] = Field(description="[a, b): episode seeds a .. b-1, a < b")
    strategies: list[Strategy] = Field(
        default_factory=_default_strategies,
        min_length=1,
        max_length=5,
        json_schema_extra={"uniqueItems": True},
    )
    particles: tuple[ParticleCount, ParticleCount] = Field(
        default=(140, 140),
        description=(
            f"[min, max] particle counts, min <= max, each in {list(PARTICLE_RANGE)}; "
            "one count drawn per seed"
        ),
    )

    @field_validator("seeds")
    @classmethod
    def _ordered_seeds(cls, v: tuple[int, int]) -> tuple[int, int]:
        if not v[0] < v[1]:
            raise ValueError(f"seeds must be [a, b] with a < b (seeds a .. b-1), got {list(v)}")
        return v

    @field_validator("particles")
    @classmethod
    def _ordered_particles(cls, v: tuple[int, int]) -> tuple[int, int]:
        if not v[0] <= v[1]:
            raise ValueError(f"particles must be [min, max] with min <= max, got {list(v)}")
        return v

    @field_validator("strategies")
    @classmethod
    def _distinct_strategies(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise ValueError(f"strategies must not repeat, got {v}")
        return v

    @property
    def rollouts(self) -> int:
        """Rollouts the job holds: seeds x strategies."""
        return (self.seeds[1] - self.seeds[0]) * len(self.strategies)


# ---------------------------------------------------------------- responses

# Response pairs are fixed-length lists rather than tuples: the JSON Schema of a tuple
# (``prefixItems``) nested in arrays trips schemathesis 4's response validator.
Pair = Annotated[list[float], Field(min_length=2, max_length=2)]
Triple = Annotated[list[float], Field(min_length=3, max_length=3)]


class CohesionOut(BaseModel):
    """The spec's metric (fractions in [0, 1])."""

    density: float
    regularity: float
    cohesiveness: float


class FourierOut(BaseModel):
    harmonics: int
    coefficients: list[Pair] = Field(description="[re, im] for n = -N..N")


class GroupOut(BaseModel):
    particle_count: int
    contour: list[Pair]
    fourier: FourierOut
    area: float
    occupied_area: float
    centroid: Pair
    cohesion: CohesionOut


class AnalyzeResponse(BaseModel):
    groups: list[GroupOut]
    main_group: int | None = Field(description="index of the main (largest) group in groups")
    frame: Literal["table", "pixel"] = "table"
    particle_radius: float | None = None


class AnalyzeBatchResponse(BaseModel):
    results: list[AnalyzeResponse]


class RefinedOut(BaseModel):
    states: list[Triple] = Field(description="[x, y, theta] per step")
    controls: list[Pair] = Field(description="[v, omega] per step")
    status: Literal["optimal", "infeasible", "timeout"]
    min_clearance: float | None = Field(description="metres; null when unknown")
    solve_time_s: float | None = None
    fallback: bool = False


class PlanResponse(BaseModel):
    action: Literal["herd", "push"]
    cohesion: CohesionOut
    candidates: list[list[Pair]]
    selected: int | None
    refined: RefinedOut


class EvaluationCreated(BaseModel):
    id: str
    status: str


class Progress(BaseModel):
    done: int
    total: int


class EvaluationStatus(BaseModel):
    id: str
    status: Literal["queued", "running", "completed", "partial", "failed", "cancelled"]
    progress: Progress
    results: dict[str, Any] | None = Field(
        default=None, description='{"episodes": [...], "aggregates": {...}} once finished'
    )
    failed: int = 0
    running: int = 0
    rollouts_per_s: float | None = None
    eta_s: float | None = None


class Health(BaseModel):
    status: str


class Readiness(BaseModel):
    status: str
    checks: dict[str, str]


# ---------------------------------------------------------------- conversions


@dataclass(frozen=True)
class RequestCell(Workspace):
    """The default cell with a request's gate point and wall segments (table frame, m).

    ``Workspace`` derives its gate from the table edge and its walls from the gate
    opening; a planning request states both explicitly, so they override those
    properties here and everything else keeps the default cell's values.
    """

    gate_point: tuple[float, float] = (0.20, 0.0)
    wall_segments: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = field(default=())

    @property
    def gate(self) -> np.ndarray:
        """The request's gate point (2,)."""
        return np.array(self.gate_point, dtype=float)

    @property
    def walls(self) -> np.ndarray:
        """The request's wall segments (k, 2, 2)."""
        return np.array(self.wall_segments, dtype=float).reshape(-1, 2, 2)


def workspace_from_request(geom: CellGeometry, particle_radius_m: float) -> RequestCell:
    """The planner ``Workspace`` of a plan request whose particles have this radius."""
    extra: dict[str, Any] = {"particle_radius_m": particle_radius_m}
    if geom.tool_length is not None:
        extra["tool_length_m"] = geom.tool_length
    return RequestCell(gate_point=geom.gate, wall_segments=tuple(geom.walls), **extra)


def finite_or_none(x: float | None) -> float | None:
    """JSON has no NaN/inf: map them to null."""
    return None if x is None or not np.isfinite(x) else float(x)


def cohesion_out(c: Any) -> CohesionOut:
    """From ``planner.cohesion.Cohesion``."""
    return CohesionOut(
        density=float(c.density), regularity=float(c.regularity), cohesiveness=float(c.cohesiveness)
    )


def refined_out(r: Any) -> RefinedOut:
    """From ``planner.mpc.RefinedTrajectory``."""
    return RefinedOut(
        states=np.asarray(r.states, dtype=float).reshape(-1, 3).tolist(),
        controls=np.asarray(r.controls, dtype=float).reshape(-1, 2).tolist(),
        status=r.status,
        min_clearance=finite_or_none(r.min_clearance),
        solve_time_s=finite_or_none(getattr(r, "solve_time_s", None)),
        fallback=bool(getattr(r, "fallback", False)),
    )


def timeout_refined(deadline_s: float) -> RefinedOut:
    """The answer when a solve ran past the service's outer deadline."""
    return RefinedOut(
        states=[], controls=[], status="timeout", min_clearance=None, solve_time_s=deadline_s
    )
