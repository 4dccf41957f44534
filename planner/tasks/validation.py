"""Checks of a :class:`Decision` against a knowledge graph: schema, indices, preconditions.

Used on every decision that comes from a model (and by tests on the rules' decisions), so
nothing that breaks a precondition reaches the executor.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace

from planner.errors import InvalidAction
from planner.tasks.base import Decision
from planner.tasks.errors import InvalidReplyError
from planner.tasks.knowledge_graph import SceneGraph
from planner.tasks.state import TaskPolicy, violations

_FENCE = re.compile(r"^```(?:json)?\s*(.*?)\s*```$", re.DOTALL)


def extract_json_object(content: str) -> dict[str, object]:
    """The single JSON object in a model's reply (a ```json fence around it is allowed).

    Raises:
        InvalidReplyError: empty, not JSON, or not an object.
    """
    text = content.strip()
    fenced = _FENCE.match(text)
    if fenced:
        text = fenced.group(1)
    if not text:
        raise InvalidReplyError("empty reply")
    try:
        data = json.loads(text)
    except ValueError:
        start, end = text.find("{"), text.rfind("}")
        if start < 0 or end <= start:
            raise InvalidReplyError(f"reply holds no JSON object: {text[:80]!r}") from None
        try:
            data = json.loads(text[start : end + 1])
        except ValueError:
            raise InvalidReplyError(f"reply is not valid JSON: {text[:80]!r}") from None
    if not isinstance(data, dict):
        raise InvalidReplyError(f"reply must be a JSON object, got {type(data).__name__}")
    return data


def normalise(decision: Decision, graph: SceneGraph) -> Decision:
    """Fill what is unambiguous: the arm of herd/push/release when one arm holds a tool;
    drop the arm and indices of check/done and the indices of grasp/release."""
    kind = decision.action
    if kind in ("check", "done"):
        return replace(decision, arm=None, group_index=None, trajectory_index=None)
    if kind in ("grasp", "release"):
        decision = replace(decision, group_index=None, trajectory_index=None)
    holding = graph.state.holding
    if decision.arm is None and kind in ("herd", "push", "release") and len(holding) == 1:
        decision = replace(decision, arm=holding[0])
    return decision


def decision_violations(
    decision: Decision, graph: SceneGraph, policy: TaskPolicy | None = None
) -> tuple[str, ...]:
    """Why ``decision`` may not execute in the cell ``graph`` describes (empty when it may)."""
    problems = list(violations(decision.action, decision.arm, graph.state, policy))
    if decision.action in ("herd", "push"):
        n = len(graph.groups)
        gi = 0 if decision.group_index is None else decision.group_index
        if n == 0:
            problems.append(f"no particle group to {decision.action}")
        elif gi >= n:
            problems.append(f"group_index {gi} out of range: {n} groups (0..{n - 1})")
        k = graph.trajectory_count
        ti = decision.trajectory_index
        if ti is not None and not k:
            problems.append(f"trajectory_index {ti} given but no candidate trajectory is listed")
        elif ti is not None and k is not None and ti >= k:
            problems.append(f"trajectory_index {ti} out of range: {k} candidate trajectories")
        elif ti is not None and graph.trajectories_group != gi:
            problems.append(
                f"trajectory_index {ti} given for group {gi}, but the candidates serve group "
                f"{graph.trajectories_group}"
            )
    return tuple(problems)


def parse_decision(
    content: str, graph: SceneGraph, policy: TaskPolicy | None = None, source: str = "llm"
) -> Decision:
    """A model reply -> a validated, normalised decision.

    Raises:
        InvalidReplyError: not a JSON object, fails the schema, or violates a precondition.
    """
    data = extract_json_object(content)
    try:
        decision = Decision.from_dict(data, source=source)
    except InvalidAction as exc:
        raise InvalidReplyError(f"reply breaks the action schema: {exc}") from None
    decision = normalise(decision, graph)
    problems = decision_violations(decision, graph, policy)
    if problems:
        raise InvalidReplyError(f"unsafe {decision.action}: " + "; ".join(problems))
    return decision
