"""Recording of MPC refine calls to JSONL, and loading them back (problems from real episodes).

One line per ``MPCRefiner.refine`` call: the call's inputs as the refiner received them
(waypoints, start, walls, clearance, reference mode, u_prev), the refiner's settings, where the
call sits in its refiner's sequence (``sequence``, ``index``: consecutive calls of one refiner
are what warm starts carry over) and what the recording run got (status, solve time,
iterations). Plain JSON, no pickle: a recorded file is data and safe to load.

Recording is off by default. It is switched on per refiner (``MPCRefiner(recorder=...)``) or
for every refiner of a process by the environment variable ``SHEEPDOG_MPC_RECORD=FILE``
(``recorder_from_env``), e.g. ``SHEEPDOG_MPC_RECORD=out/mpc.jsonl sheepdog demo --seed 1``.
Lines are appended with one ``write`` on a file opened in append mode, so worker processes
of one evaluation can share a file.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import threading
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import InvalidInput
from planner.mpc.settings import MPCSettings

RECORD_ENV = "SHEEPDOG_MPC_RECORD"
FORMAT_VERSION = 1
_counter = itertools.count()


@dataclass(frozen=True, eq=False)
class RecordedProblem:
    """One recorded refine call (table frame, metres, radians).

    Attributes:
        waypoints: (m, 2) waypoints as passed.
        start: (3,) start pose [x, y, theta].
        walls: (k, 2, 2) wall segments.
        clearance_m: the requested clearance (None: the settings' default).
        reference: ``"segment"`` or ``"path"``.
        u_prev: (2,) input before the horizon [v, omega].
        free_heading: whether the start's yaw was left to the refiner.
        settings: the refiner's settings.
        sequence: id of the refiner that made the call (calls of one refiner in ``index``
            order are the sequence a warm start carries over).
        index: position of the call in its sequence (0, 1, ...).
        status, solve_time_s, iterations: what the recording run got.
    """

    waypoints: np.ndarray
    start: np.ndarray
    walls: np.ndarray
    clearance_m: float | None
    reference: str
    u_prev: np.ndarray
    settings: MPCSettings
    free_heading: bool = False
    sequence: str = ""
    index: int = 0
    status: str = ""
    solve_time_s: float = math.nan
    iterations: int = 0

    def to_json(self) -> str:
        """One JSON line (no trailing newline)."""
        return json.dumps(
            {
                "version": FORMAT_VERSION,
                "waypoints": self.waypoints.tolist(),
                "start": self.start.tolist(),
                "walls": self.walls.tolist(),
                "clearance_m": self.clearance_m,
                "reference": self.reference,
                "u_prev": self.u_prev.tolist(),
                "free_heading": self.free_heading,
                "settings": asdict(self.settings),
                "sequence": self.sequence,
                "index": self.index,
                "status": self.status,
                "solve_time_s": self.solve_time_s,
                "iterations": self.iterations,
            },
            separators=(",", ":"),
        )

    @classmethod
    def from_json(cls, line: str) -> RecordedProblem:
        """Parse one line written by :meth:`to_json`.

        Raises:
            InvalidInput: not JSON, an unknown version, or missing/ill-typed fields.
        """
        try:
            d = json.loads(line)
            if d.get("version") != FORMAT_VERSION:
                raise InvalidInput(f"recorded MPC problem version {d.get('version')!r}")
            known = {f.name for f in fields(MPCSettings)}
            settings = MPCSettings(**{k: v for k, v in d["settings"].items() if k in known})
            walls = np.array(d["walls"], dtype=float).reshape(-1, 2, 2)
            clearance = d["clearance_m"]
            return cls(
                waypoints=np.array(d["waypoints"], dtype=float).reshape(-1, 2),
                start=np.array(d["start"], dtype=float).reshape(3),
                walls=walls,
                clearance_m=None if clearance is None else float(clearance),
                reference=str(d["reference"]),
                u_prev=np.array(d["u_prev"], dtype=float).reshape(2),
                free_heading=bool(d.get("free_heading", False)),
                settings=settings,
                sequence=str(d.get("sequence", "")),
                index=int(d.get("index", 0)),
                status=str(d.get("status", "")),
                solve_time_s=float(d.get("solve_time_s", math.nan)),
                iterations=int(d.get("iterations", 0)),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            if isinstance(exc, InvalidInput):
                raise
            raise InvalidInput(f"not a recorded MPC problem: {exc}") from None


class ProblemRecorder:
    """Appends refine calls to a JSONL file (thread-safe; one line per call).

    Args:
        path: the JSONL file (created with its folder; appended to if it exists).
        label: prefix of this recorder's sequence ids (default: the process id).
    """

    def __init__(self, path: str | os.PathLike[str], label: str | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._label = label if label is not None else f"p{os.getpid()}"
        self._lock = threading.Lock()

    def new_sequence(self) -> str:
        """A fresh sequence id (one per refiner)."""
        return f"{self._label}-{next(_counter)}"

    def write(self, problem: RecordedProblem) -> None:
        """Append one problem as a line (a single ``write`` in append mode)."""
        data = (problem.to_json() + "\n").encode()
        with self._lock:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(fd, data)
            finally:
                os.close(fd)


def recorder_from_env() -> ProblemRecorder | None:
    """A recorder writing to ``$SHEEPDOG_MPC_RECORD``, or None when it is unset or empty."""
    target = os.environ.get(RECORD_ENV, "")
    return ProblemRecorder(target) if target else None


def load_problems(path: str | os.PathLike[str]) -> list[RecordedProblem]:
    """Every problem of a JSONL file, in file order (blank lines skipped).

    Raises:
        InvalidInput: a line that is not a recorded problem (the message names the line).
    """
    out: list[RecordedProblem] = []
    with open(path, encoding="utf-8") as fh:
        for number, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                out.append(RecordedProblem.from_json(line))
            except InvalidInput as exc:
                raise InvalidInput(f"{path}:{number}: {exc}") from None
    return out


def sequences(problems: list[RecordedProblem]) -> list[list[RecordedProblem]]:
    """Problems grouped by sequence (first-seen order), each sorted by index."""
    groups: dict[str, list[RecordedProblem]] = {}
    for p in problems:
        groups.setdefault(p.sequence, []).append(p)
    return [sorted(g, key=lambda p: p.index) for g in groups.values()]


SOLVER_FIELDS = ("solver", "qpsol", "hessian", "max_iter", "tol_du", "hessian_reg", "codegen")
"""Settings fields that configure the solver rather than pose the problem."""


def current_solver(settings: MPCSettings) -> MPCSettings:
    """``settings`` (a recorded call's) with today's solver configuration: the problem
    (horizon, model, weights, limits, clearance, tool) and the caller's ``fallback_solver``
    and ``deadline_s`` as recorded, the ``SOLVER_FIELDS`` from ``MPCSettings()``. A recorded
    problem replayed this way measures the refiner as the code now builds it, not as it was
    when the call was recorded."""
    today = MPCSettings()
    return replace(settings, **{name: getattr(today, name) for name in SOLVER_FIELDS})


def replay_kwargs(problem: RecordedProblem) -> dict[str, Any]:
    """Keyword arguments of ``MPCRefiner.refine`` that repeat the recorded call."""
    return {
        "waypoints": problem.waypoints,
        "start": problem.start,
        "walls": problem.walls,
        "clearance_m": problem.clearance_m,
        "reference": problem.reference,
        "u_prev": problem.u_prev,
        "free_heading": problem.free_heading,
    }
