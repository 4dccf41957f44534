"""What every task planner produces: a :class:`Decision`, and the :class:`TaskPlanner` Protocol.

A decision names the next action and its symbolic arguments (arm, group, trajectory); the
closed loop turns it into an action value with a path from the motion pipeline
(:func:`decision_to_action`). The rule-based and the LLM planner return the same type.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from planner.errors import InvalidAction
from planner.tasks.actions import (
    ACTION_KINDS,
    ARMS,
    Action,
    Check,
    Grasp,
    Herd,
    Push,
    Release,
)
from planner.tasks.state import DONE

if TYPE_CHECKING:
    from planner.tasks.knowledge_graph import SceneGraph

DECISION_KINDS: tuple[str, ...] = (*ACTION_KINDS, DONE)
SOURCES: tuple[str, ...] = ("rules", "llm", "fallback", "replay", "vlm")
MAX_REASON_CHARS = 500


def _index(name: str, value: object) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise InvalidAction(f"{name} must be an integer >= 0 or null, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Decision:
    """The next step of the task.

    Attributes:
        action: one of ``DECISION_KINDS`` (Table II plus the terminal ``"done"``).
        arm: the acting arm for grasp/herd/push/release, None for check/done.
        group_index: index into the scene's groups (largest first) for herd/push; None means
            the main group.
        trajectory_index: index into the candidate trajectories of that group; None lets
            the motion pipeline choose.
        reason: a short human-readable justification (truncated to 500 characters).
        source: who decided: ``"rules"``, ``"llm"``, ``"fallback"`` (rules after an LLM
            failure), ``"replay"`` or ``"vlm"``.
        trajectory_source: who chose ``trajectory_index`` (one of ``SOURCES``; the VLM's
            start choice sets ``"vlm"``), None when no index is set.
    """

    action: str
    arm: str | None = None
    group_index: int | None = None
    trajectory_index: int | None = None
    reason: str = ""
    source: str = "rules"
    trajectory_source: str | None = None

    def __post_init__(self) -> None:
        if self.action not in DECISION_KINDS:
            raise InvalidAction(f"action must be one of {DECISION_KINDS}, got {self.action!r}")
        if self.arm is not None and self.arm not in ARMS:
            raise InvalidAction(f"arm must be one of {ARMS} or null, got {self.arm!r}")
        object.__setattr__(self, "group_index", _index("group_index", self.group_index))
        object.__setattr__(
            self, "trajectory_index", _index("trajectory_index", self.trajectory_index)
        )
        if not isinstance(self.reason, str):
            raise InvalidAction(f"reason must be a string, got {type(self.reason).__name__}")
        object.__setattr__(self, "reason", self.reason[:MAX_REASON_CHARS])
        if self.source not in SOURCES:
            raise InvalidAction(f"source must be one of {SOURCES}, got {self.source!r}")
        ts = self.trajectory_source
        if self.trajectory_index is None:
            ts = None
        elif ts is None:
            ts = self.source
        if ts is not None and ts not in SOURCES:
            raise InvalidAction(f"trajectory_source must be one of {SOURCES}, got {ts!r}")
        object.__setattr__(self, "trajectory_source", ts)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict with every field."""
        return {
            "action": self.action,
            "arm": self.arm,
            "group_index": self.group_index,
            "trajectory_index": self.trajectory_index,
            "reason": self.reason,
            "source": self.source,
            "trajectory_source": self.trajectory_source,
        }

    @classmethod
    def from_dict(cls, data: object, source: str | None = None) -> Decision:
        """Build a decision from a dict (e.g. parsed JSON); unknown keys are ignored.

        Raises:
            InvalidAction: not a dict or a field fails validation.
        """
        if not isinstance(data, dict):
            raise InvalidAction(f"a decision must be a JSON object, got {type(data).__name__}")
        if "action" not in data:
            raise InvalidAction("a decision needs an 'action' field")
        return cls(
            action=data["action"],
            arm=data.get("arm"),
            group_index=data.get("group_index"),
            trajectory_index=data.get("trajectory_index"),
            reason=data.get("reason") or "",
            source=source or data.get("source") or "rules",
        )


class TaskPlanner(Protocol):
    """A high-level planner: the knowledge graph of the latest observation -> next decision.

    Implementations never raise for a well-formed graph: a backend failure ends in a
    fallback decision, so the closed loop always gets a valid next step.
    """

    def decide(self, graph: SceneGraph) -> Decision:
        """The next decision for the cell described by ``graph``."""
        ...


def decision_to_action(
    decision: Decision,
    path: object = None,
    headings: object = None,
    candidates: Sequence[object] | None = None,
) -> Action:
    """The action value of a decision; herd/push take the path the pipeline planned.

    Args:
        decision: the planner's decision.
        path: (m, 2) tooltip waypoints, metres, table frame (herd/push only).
        headings: optional (m,) tool headings, radians.
        candidates: when ``path`` is None, the candidate trajectories (each (m, 2)) to take
            ``candidates[decision.trajectory_index or 0]`` from.

    Raises:
        InvalidAction: ``done`` (no action), a missing arm, a missing/invalid path, or a
            trajectory index out of the candidates' range.
    """
    kind, arm = decision.action, decision.arm
    if kind == DONE:
        raise InvalidAction("a 'done' decision has no action to execute")
    if kind == "check":
        return Check()
    if arm is None:
        raise InvalidAction(f"{kind} needs an arm in {ARMS}")
    if kind == "grasp":
        return Grasp(arm)
    if kind == "release":
        return Release(arm)
    if path is None and candidates is not None:
        index = decision.trajectory_index or 0
        if index >= len(candidates):
            raise InvalidAction(
                f"trajectory_index {index} out of range: {len(candidates)} candidate trajectories"
            )
        path = candidates[index]
    if path is None:
        raise InvalidAction(f"{kind} needs the path planned for it")
    cls = Herd if kind == "herd" else Push
    return cls(arm, path, headings, decision.trajectory_index or 0)  # type: ignore[arg-type]
