"""Paths of the cell's models in ``urdf/`` (one folder per model), computed from this file.

The URDFs model ``planner.workspace.default_workspace()``'s geometry (table, gate, box, a
0.10 m T-tool, 13 mm candies); ``twin.cell`` checks that its workspace matches them.
"""

from __future__ import annotations

from pathlib import Path

from twin.errors import InvalidConfig

MODELS: tuple[str, ...] = ("ur3", "t_tool", "table", "gate", "box", "rack", "particle")
"""Every model folder under ``urdf/``."""


def urdf_root() -> Path:
    """The repository's ``urdf/`` folder (next to the ``twin`` package)."""
    return Path(__file__).resolve().parent.parent / "urdf"


def urdf_path(model: str, variant: str | None = None) -> Path:
    """Path of ``urdf/<model>/<variant or model>.urdf``.

    Args:
        model: one of ``MODELS``.
        variant: another file in the same folder (e.g. ``"disc"`` in ``particle/``).

    Raises:
        InvalidConfig: unknown model or missing file.
    """
    if model not in MODELS:
        raise InvalidConfig(f"unknown model {model!r}; valid: {MODELS}")
    path = urdf_root() / model / f"{variant or model}.urdf"
    if not path.is_file():
        raise InvalidConfig(f"model file {path} does not exist")
    return path
