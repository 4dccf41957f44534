"""An earlier revision's ``planner`` package beside today's, for timing both in one run.

``baseline_package(revision)`` extracts ``planner/`` of a git revision (``git archive``)
into a temporary folder as the package ``pbase`` (its ``planner`` imports rewritten) and
imports it; ``loop_path_of(pbase, frame, calibration, workspace)`` gives a callable that
runs that revision's loop path (``camera_scene.centres_from_image`` with a
``TableTracker``, then ``perceive``) on a twin frame, with today's calibration and
workspace rebuilt as the baseline's own classes. ``bench_perception --baseline REV`` uses
them to print the loop path's time against REV's, measured in turn in the same run.
"""

from __future__ import annotations

import dataclasses
import importlib
import io
import re
import subprocess
import sys
import tarfile
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np

_IMPORT = re.compile(r"\b(from|import) planner([. ])")


def baseline_package(revision: str, root: Path | None = None) -> ModuleType:
    """The ``planner`` package of ``revision`` imported as ``pbase`` (a temporary copy).

    Raises:
        subprocess.CalledProcessError: git does not know the revision.
    """
    root = Path(__file__).resolve().parents[1] if root is None else root
    archive = subprocess.run(
        ["git", "archive", revision, "planner"], cwd=root, check=True, capture_output=True
    ).stdout
    into = Path(tempfile.mkdtemp(prefix="pbase-"))
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    (into / "planner").rename(into / "pbase")
    for path in (into / "pbase").rglob("*.py"):
        path.write_text(_IMPORT.sub(r"\1 pbase\2", path.read_text()))
    sys.path.insert(0, str(into))
    return importlib.import_module("pbase")


def _rebuilt(value: object, cls: type) -> object:
    """A frozen dataclass value as the same-named class of the baseline (same fields)."""
    fields = [f for f in dataclasses.fields(cls) if f.init]
    return cls(**{f.name: getattr(value, f.name) for f in fields})


def loop_path_of(
    pbase: ModuleType, frame: np.ndarray, calibration: object, workspace: object
) -> Callable[[], object]:
    """The baseline's loop path on one frame (its tracker kept between calls)."""
    scene = importlib.import_module("pbase.camera_scene")
    tracker = importlib.import_module("pbase.table_tracker").TableTracker()
    cal = _rebuilt(calibration, importlib.import_module("pbase.calibration").CameraCalibration)
    ws = _rebuilt(workspace, importlib.import_module("pbase.workspace").Workspace)

    def run() -> object:
        return scene.perceive(scene.centres_from_image(frame, cal, ws, tracker=tracker), ws, 5)

    return run
