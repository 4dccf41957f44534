"""Job specifications and their expansion into rollout tasks.

A job is a grid: seeds x strategies x parameter sets, with one particle count per seed. Each
rollout becomes a :class:`TaskSpec` with a stable id, so a job can be stored, resumed and
deduplicated. Particle counts are drawn per seed from ``numpy.random.SeedSequence(entropy,
spawn_key=(seed,))``: they depend only on the seed (the same scene for every strategy and
parameter set), never on worker count, scheduling order or ``PYTHONHASHSEED``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.batch.errors import InvalidJobSpec

KNOWN_STRATEGIES = ("herd", "direct", "mpc-direct", "landmark", "strombom")
"""Strategy names of the spec (``../shared/spec/README.md``)."""

DEFAULT_TASK = "twin.rollout:run_episode"
DEFAULT_ENTROPY = 0x5EED_D06
MAX_TASKS = 200_000
MAX_PARTICLES = 10_000
MAX_SEED = 2**63 - 1

_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")
_PARAM_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]{0,63}$")
_TASK_RE = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_]\w*)*([:.][A-Za-z_]\w*)$")

Scalar = bool | int | float | str | None


def _int_pair(value: Any, name: str) -> tuple[int, int]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence) or len(value) != 2:
        raise InvalidJobSpec(f"{name} must be a pair [a, b] of integers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            raise InvalidJobSpec(f"{name} must hold integers, got {value!r}")
        out.append(int(v))
    return out[0], out[1]


def _check_scalar(key: str, v: Any) -> Scalar:
    if v is None or isinstance(v, bool | str):
        if isinstance(v, str) and len(v) > 200:
            raise InvalidJobSpec(f"params[{key!r}] strings must be at most 200 characters")
        return v
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        if not math.isfinite(float(v)):
            raise InvalidJobSpec(f"params[{key!r}] must hold finite numbers, got {v!r}")
        return float(v)
    raise InvalidJobSpec(
        f"params[{key!r}] values must be numbers, strings, booleans or null, got {type(v).__name__}"
    )


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys and no whitespace: the same text for equal values."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclass(frozen=True)
class JobSpec:
    """What to evaluate.

    Attributes:
        seeds: ``(a, b)``: episode seeds ``a .. b-1`` (``0 <= a < b``).
        strategies: strategy names, each from :data:`KNOWN_STRATEGIES`, no repeats.
        particles: ``(min, max)`` particle counts, inclusive; one count drawn per seed.
        params: parameter grid ``{name: [value, ...]}``; every combination is one parameter
            set passed to the task function as a dict (empty grid: one empty set).
        job_id: client-chosen job id (``[A-Za-z0-9][A-Za-z0-9_.-]{0,63}``), or None for a new
            random id. Submitting an existing id returns that job.
        idempotency_key: client key (1..200 characters); submitting it again returns the job
            first created with it.
        task: dotted path ``package.module:function`` of the rollout function
            ``fn(seed: int, strategy: str, particles: int, params: dict) -> dict``.
        entropy: root entropy of the per-seed ``SeedSequence`` (particle-count draws).
    """

    seeds: tuple[int, int]
    strategies: tuple[str, ...] = ("herd",)
    particles: tuple[int, int] = (74, 140)
    params: Mapping[str, Sequence[Scalar]] = field(default_factory=dict)
    job_id: str | None = None
    idempotency_key: str | None = None
    task: str = DEFAULT_TASK
    entropy: int = DEFAULT_ENTROPY

    def __post_init__(self) -> None:
        a, b = _int_pair(self.seeds, "seeds")
        if not (0 <= a < b <= MAX_SEED):
            raise InvalidJobSpec(f"seeds must be [a, b] with 0 <= a < b, got {[a, b]}")
        lo, hi = _int_pair(self.particles, "particles")
        if not (1 <= lo <= hi <= MAX_PARTICLES):
            raise InvalidJobSpec(
                f"particles must be [min, max] with 1 <= min <= max <= {MAX_PARTICLES}, "
                f"got {[lo, hi]}"
            )
        strategies = self.strategies
        if isinstance(strategies, str):
            strategies = (strategies,)
        if not isinstance(strategies, Sequence) or len(strategies) == 0:
            raise InvalidJobSpec(f"strategies must be a non-empty list, got {self.strategies!r}")
        for s in strategies:
            if s not in KNOWN_STRATEGIES:
                raise InvalidJobSpec(
                    f"unknown strategy {s!r}; valid: {', '.join(KNOWN_STRATEGIES)}"
                )
        if len(set(strategies)) != len(strategies):
            raise InvalidJobSpec(f"strategies must not repeat, got {list(strategies)}")
        if not isinstance(self.params, Mapping):
            raise InvalidJobSpec(f"params must be a mapping name -> list, got {self.params!r}")
        params: dict[str, list[Scalar]] = {}
        for key, values in self.params.items():
            if not isinstance(key, str) or not _PARAM_RE.match(key):
                raise InvalidJobSpec(f"parameter names must be identifiers, got {key!r}")
            if isinstance(values, str | bytes) or not isinstance(values, Sequence):
                raise InvalidJobSpec(f"params[{key!r}] must be a list of values, got {values!r}")
            if not 1 <= len(values) <= 1000:
                raise InvalidJobSpec(f"params[{key!r}] must hold 1..1000 values, got {len(values)}")
            checked = [_check_scalar(key, v) for v in values]
            if len({canonical_json(v) for v in checked}) != len(checked):
                raise InvalidJobSpec(f"params[{key!r}] must not repeat values, got {checked}")
            params[key] = checked
        if self.job_id is not None and (
            not isinstance(self.job_id, str) or not _ID_RE.match(self.job_id)
        ):
            raise InvalidJobSpec(
                f"job_id must match [A-Za-z0-9][A-Za-z0-9_.-]{{0,63}}, got {self.job_id!r}"
            )
        idem = self.idempotency_key
        if idem is not None and (not isinstance(idem, str) or not 1 <= len(idem) <= 200):
            raise InvalidJobSpec(f"idempotency_key must be 1..200 characters, got {idem!r}")
        if not isinstance(self.task, str) or not _TASK_RE.match(self.task):
            raise InvalidJobSpec(
                f"task must be a dotted path 'package.module:function', got {self.task!r}"
            )
        if isinstance(self.entropy, bool) or not isinstance(self.entropy, int) or self.entropy < 0:
            raise InvalidJobSpec(f"entropy must be a non-negative integer, got {self.entropy!r}")
        object.__setattr__(self, "seeds", (a, b))
        object.__setattr__(self, "particles", (lo, hi))
        object.__setattr__(self, "strategies", tuple(strategies))
        object.__setattr__(self, "params", params)
        n_sets = math.prod(len(v) for v in params.values())
        total = (b - a) * len(strategies) * n_sets
        if total > MAX_TASKS:
            raise InvalidJobSpec(f"the job has {total} rollouts; at most {MAX_TASKS} are allowed")

    @property
    def total(self) -> int:
        """Number of rollouts in the job."""
        n_sets = math.prod(len(v) for v in self.params.values())
        return (self.seeds[1] - self.seeds[0]) * len(self.strategies) * n_sets

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able form (the store keeps this)."""
        return {
            "seeds": list(self.seeds),
            "strategies": list(self.strategies),
            "particles": list(self.particles),
            "params": {k: list(v) for k, v in self.params.items()},
            "job_id": self.job_id,
            "idempotency_key": self.idempotency_key,
            "task": self.task,
            "entropy": self.entropy,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> JobSpec:
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`InvalidJobSpec`."""
        allowed = set(cls.__dataclass_fields__)
        unknown = set(data) - allowed
        if unknown:
            raise InvalidJobSpec(f"unknown job fields {sorted(unknown)}; valid: {sorted(allowed)}")
        if "seeds" not in data:
            raise InvalidJobSpec("a job needs 'seeds' [a, b]")
        return cls(**dict(data))

    @classmethod
    def from_request(cls, data: Mapping[str, Any]) -> JobSpec:
        """A job from an untrusted client (HTTP body): only ``seeds``, ``strategies``,
        ``particles``, ``params``, ``job_id`` and ``idempotency_key``; ``task`` and ``entropy``
        are server-side choices and raise :class:`InvalidJobSpec` like any unknown field."""
        if not isinstance(data, Mapping):
            raise InvalidJobSpec(f"an evaluation request must be a JSON object, got {data!r}")
        allowed = {"seeds", "strategies", "particles", "params", "job_id", "idempotency_key"}
        unknown = set(data) - allowed
        if unknown:
            raise InvalidJobSpec(f"unknown job fields {sorted(unknown)}; valid: {sorted(allowed)}")
        return cls.from_dict(data)

    def fingerprint(self) -> str:
        """SHA-256 of what the job computes (everything but ``job_id``/``idempotency_key``)."""
        d = self.to_dict()
        d.pop("job_id")
        d.pop("idempotency_key")
        return hashlib.sha256(canonical_json(d).encode()).hexdigest()

    def parameter_sets(self) -> list[dict[str, Scalar]]:
        """Every combination of the grid, in the grid's key order (one empty dict if none)."""
        keys = list(self.params)
        return [
            dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*(self.params[k] for k in keys))
        ]

    def particle_count(self, seed: int) -> int:
        """Particle count of ``seed``: drawn from ``SeedSequence(entropy, spawn_key=(seed,))``."""
        lo, hi = self.particles
        if lo == hi:
            return lo
        ss = np.random.SeedSequence(entropy=self.entropy, spawn_key=(seed,))
        return int(np.random.default_rng(ss).integers(lo, hi + 1))


@dataclass(frozen=True)
class TaskSpec:
    """One rollout of a job.

    Attributes:
        task_id: stable id ``s{seed}-{strategy}`` plus ``-p{hash}`` of the parameter set.
        ord: position in the job (seed-major, then strategy, then parameter set).
        seed: episode seed passed to the task function.
        strategy: strategy name.
        particles: particle count.
        params: parameter set passed to the task function.
        param_index: index of the parameter set in :meth:`JobSpec.parameter_sets`.
    """

    task_id: str
    ord: int
    seed: int
    strategy: str
    particles: int
    params: dict[str, Scalar]
    param_index: int


def param_tag(params: Mapping[str, Scalar]) -> str:
    """Short stable tag of a parameter set ('' for the empty set)."""
    if not params:
        return ""
    return hashlib.sha256(canonical_json(dict(params)).encode()).hexdigest()[:10]


def expand(spec: JobSpec) -> list[TaskSpec]:
    """All rollouts of ``spec`` in a deterministic order with stable ids."""
    sets = spec.parameter_sets()
    tags = [param_tag(p) for p in sets]
    tasks: list[TaskSpec] = []
    for seed in range(*spec.seeds):
        n = spec.particle_count(seed)
        for strategy in spec.strategies:
            for i, (p, tag) in enumerate(zip(sets, tags, strict=True)):
                tid = f"s{seed}-{strategy}" + (f"-p{tag}" if tag else "")
                tasks.append(TaskSpec(tid, len(tasks), seed, strategy, n, dict(p), i))
    return tasks
