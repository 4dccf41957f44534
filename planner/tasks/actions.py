"""The action vocabulary of the paper's Table II as typed values (table frame, metres).

``grasp`` takes a tool from the rack, ``herd`` pushes the group a short way along a path,
``push`` drives it along the whole path through the gate, ``check`` observes and counts what is
left, ``release`` puts the tool back and sends the arm home.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from planner.errors import InvalidAction
from planner.geometry import as_points

Arm = Literal["left", "right"]
ARMS: tuple[str, ...] = ("left", "right")
ACTION_KINDS: tuple[str, ...] = ("grasp", "herd", "push", "check", "release")
"""The paper's Table II motion functions, in the order of a typical episode."""
ARM_ACTIONS: frozenset[str] = frozenset({"grasp", "herd", "push", "release"})
"""The kinds that name the arm that performs them (``check`` only observes)."""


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
        index = self.trajectory_index
        if isinstance(index, bool) or not isinstance(index, int | np.integer) or index < 0:
            raise InvalidAction(f"trajectory_index must be an integer >= 0, got {index!r}")
        object.__setattr__(self, "trajectory_index", int(index))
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


def action_to_dict(action: Action) -> dict[str, Any]:
    """JSON-ready dict of an action: ``{"action", "arm"?, "path"?, "headings"?, ...}``.

    Paths are lists of ``[x, y]`` in metres (table frame), headings in radians.
    """
    if isinstance(action, Check):
        return {"action": "check"}
    if isinstance(action, Grasp | Release):
        return {"action": action.name, "arm": action.arm}
    if isinstance(action, Herd | Push):
        return {
            "action": action.name,
            "arm": action.arm,
            "path": action.path.tolist(),
            "headings": None if action.headings is None else action.headings.tolist(),
            "trajectory_index": action.trajectory_index,
        }
    raise InvalidAction(f"not an action value: {type(action).__name__}")


def action_from_dict(data: object) -> Action:
    """Rebuild an action from :func:`action_to_dict` output (e.g. parsed JSON).

    Raises:
        InvalidAction: not a dict, unknown ``action``, missing or ill-typed fields.
    """
    if not isinstance(data, dict):
        raise InvalidAction(f"an action must be a JSON object, got {type(data).__name__}")
    kind = data.get("action")
    if kind not in ACTION_KINDS:
        raise InvalidAction(f"action must be one of {ACTION_KINDS}, got {kind!r}")
    if kind == "check":
        return Check()
    arm = data.get("arm")
    if not isinstance(arm, str):
        raise InvalidAction(f"{kind} needs an arm in {ARMS}, got {arm!r}")
    if kind == "grasp":
        return Grasp(arm)
    if kind == "release":
        return Release(arm)
    if "path" not in data:
        raise InvalidAction(f"{kind} needs a path of [x, y] waypoints (metres)")
    index = data.get("trajectory_index", 0)
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise InvalidAction(f"trajectory_index must be an integer >= 0, got {index!r}")
    cls = Herd if kind == "herd" else Push
    return cls(arm, data["path"], data.get("headings"), index)
