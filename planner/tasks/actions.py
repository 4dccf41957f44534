"""The action vocabulary of the paper's Table II as typed values (table frame, metres).

``grasp`` takes a tool from the rack, ``herd`` pushes the group a short way along a path,
``push`` drives it along the whole path through the gate, ``check`` observes and counts what is
left, ``release`` puts the tool back and sends the arm home.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from planner.errors import InvalidAction
from planner.geometry import as_points

Arm = Literal["left", "right"]
ARMS: tuple[str, ...] = ("left", "right")


def _check_arm(arm: str) -> None:
    if arm not in ARMS:
        raise InvalidAction(f"arm must be one of {ARMS}, got {arm!r}")


@dataclass(frozen=True)
class Grasp:
    """Take the T-tool of ``arm`` from its rack."""

    arm: str
    name: str = field(default="grasp", init=False)

    def __post_init__(self) -> None:
        _check_arm(self.arm)


@dataclass(frozen=True)
class Release:
    """Return the tool of ``arm`` to its rack and move the arm home."""

    arm: str
    name: str = field(default="release", init=False)

    def __post_init__(self) -> None:
        _check_arm(self.arm)


@dataclass(frozen=True)
class Check:
    """Observe the scene and count the particles left on the table."""

    name: str = field(default="check", init=False)


@dataclass(frozen=True, eq=False)
class _PathAction:
    arm: str
    path: np.ndarray  # (m, 2) tooltip waypoints, metres, table frame
    headings: np.ndarray | None = None  # (m,) tool heading per waypoint, radians, optional
    trajectory_index: int = 0

    def __post_init__(self) -> None:
        _check_arm(self.arm)
        try:
            pts = as_points(self.path, "path", min_points=2)
        except ValueError as exc:
            raise InvalidAction(str(exc)) from None
        pts.setflags(write=False)
        object.__setattr__(self, "path", pts)
        if self.headings is not None:
            h = np.array(self.headings, dtype=float).reshape(-1)
            if h.shape[0] != pts.shape[0] or not np.all(np.isfinite(h)):
                raise InvalidAction("headings must be finite and one per path point")
            h.setflags(write=False)
            object.__setattr__(self, "headings", h)


@dataclass(frozen=True, eq=False)
class Herd(_PathAction):
    """Push the group a short way: the tooltip follows ``path`` (usually two waypoints)."""

    name: str = field(default="herd", init=False)


@dataclass(frozen=True, eq=False)
class Push(_PathAction):
    """Push the group along the whole ``path`` to and through the gate."""

    name: str = field(default="push", init=False)


Action = Grasp | Herd | Push | Check | Release
