"""The versioned few-shot prompt of the LLM task planner (the paper's prompt approach).

System message: the role, the Table II motion functions, their preconditions, the decision
rules with the configured thresholds, and the JSON answer schema. Then few-shot examples
(the grounding of an example cell -> the answer the rules give), then the current
grounding. Bump ``PROMPT_VERSION`` whenever the text changes: recorded responses are keyed
on the exact messages.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from planner.tasks.grounding import grounding_text
from planner.tasks.knowledge_graph import SceneGraph, observe
from planner.tasks.rules import RuleSettings
from planner.tasks.state import TaskState
from planner.workspace import default_workspace

PROMPT_VERSION = "sheepdog-task/4"

_SYSTEM = """\
You are the high-level task planner of a dual-arm robot (two UR3 arms, each with a T-shaped \
tool on its own rack) that herds small particles on a table through a gate into a box while \
keeping the pile cohesive. Each turn you read the current scene and choose the next action.

Actions (motion functions):
- grasp(arm): move the arm and grasp its tool from its rack. Only for an arm without a tool.
- herd(arm, group): slightly push a particle group closer to the gate (a short move). \
Needs the arm to hold its tool and particles on the table.
- push(arm, group): push the particle group directly to and through the gate. Needs the tool.
- check(): count what is left on the table and compute the trajectories for the next round.
- release(arm): put the tool back on its rack and send the arm home. Only after a check that \
counted no particle on the table.
- done: the task is complete (every tool is back and the last check counted 0 particles).

Rules of thumb:
- Herd a group while it is farther than {near:.2f} m from the gate or its cohesiveness is \
below {coh:.2f}; push it when it is near the gate and compact.
- With several groups of {min_group} or more particles, work on the outlying group (the one \
farthest from the gate) first.
- Check after every push, and after a herd when {few} or fewer particles remain.

Answer with exactly one JSON object and nothing else:
{{"action": "grasp|herd|push|check|release|done", "arm": "left|right|null", \
"group_index": integer or null, "trajectory_index": integer or null, "reason": "short text"}}
group_index counts groups as listed (0 is the main group). trajectory_index picks one of the \
listed candidate trajectories, only for a herd or push of the group they serve (null takes the \
rule's choice); prefer the rule's choice unless another start clearly serves the group better. \
Particle counts come from the camera; the delivered count is an estimate."""


@dataclass(frozen=True)
class _Cohesion:
    density: float
    regularity: float

    @property
    def cohesiveness(self) -> float:
        return self.density * self.regularity


@dataclass(frozen=True)
class _Group:
    """A few-shot example group (what the knowledge graph reads from a scene group)."""

    particle_count: int
    centroid: tuple[float, float]
    cohesion: _Cohesion
    area: float = 0.01
    occupied_area: float = 0.005


@dataclass(frozen=True)
class _Scene:
    groups: tuple[_Group, ...]
    frame: str = "table"


def _g(n: int, x: float, y: float, density: float, regularity: float) -> _Group:
    return _Group(n, (x, y), _Cohesion(density, regularity))


_HERD_CANDIDATES = (
    ((-0.24, 0.10), (-0.06, 0.05), (0.07, 0.02), (0.20, 0.0)),
    ((-0.20, -0.01), (-0.05, 0.01), (0.07, 0.0), (0.20, 0.0)),
    ((-0.10, 0.14), (0.02, 0.07), (0.20, 0.0)),
)
"""Example candidates (the action tree's shape: farthest point -> centroids -> gate)."""

_EXAMPLES: tuple[tuple[_Scene, TaskState, object, int | None, dict[str, Any]], ...] = (
    (
        _Scene((_g(120, -0.15, 0.06, 0.45, 0.69),)),
        TaskState(),
        None,
        None,
        {"action": "grasp", "arm": "left", "reason": "no tool held; the group is on the left"},
    ),
    (
        _Scene((_g(120, -0.15, 0.06, 0.45, 0.69),)),
        TaskState(holding=("left",), steps=1, last_action="grasp", seen_initial=120),
        _HERD_CANDIDATES,
        0,
        {
            "action": "herd",
            "arm": "left",
            "group_index": 0,
            "trajectory_index": 0,
            "reason": "far from the gate and loose; start at the most outlying particle",
        },
    ),
    (
        _Scene((_g(70, 0.02, 0.03, 0.70, 0.90), _g(12, -0.25, -0.18, 0.55, 0.80))),
        TaskState(
            holding=("left", "right"), steps=6, last_action="herd", herds=4, seen_initial=120
        ),
        None,
        None,
        {"action": "herd", "arm": "right", "group_index": 1, "reason": "outlying group first"},
    ),
    (
        _Scene((_g(9, 0.12, -0.02, 0.66, 0.88),)),
        TaskState(
            holding=("left",), steps=9, last_action="push", herds=7, pushes=1, seen_initial=120
        ),
        None,
        None,
        {"action": "check", "reason": "check the progress after a push"},
    ),
    (
        _Scene(()),
        TaskState(
            holding=("left",),
            checked_on_table=0,
            steps=12,
            last_action="check",
            herds=8,
            pushes=2,
            seen_initial=120,
        ),
        None,
        None,
        {"action": "release", "arm": "left", "reason": "the check counted no particle left"},
    ),
)


def examples() -> list[tuple[SceneGraph, dict[str, Any]]]:
    """The few-shot examples as (knowledge graph, answer) pairs, in the default cell."""
    ws = default_workspace()
    pairs = []
    for scene, state, candidates, rule, answer in _EXAMPLES:
        full = {"arm": None, "group_index": None, "trajectory_index": None, **answer}
        graph = observe(scene, ws, state, candidates=candidates, rule_choice=rule)  # type: ignore[arg-type]
        pairs.append((graph, full))
    return pairs


def system_message(rules: RuleSettings) -> str:
    """The system text with the configured thresholds filled in."""
    return _SYSTEM.format(
        near=rules.near_gate_m,
        coh=rules.cohesion_threshold,
        min_group=rules.min_group_particles,
        few=rules.few_particles,
    )


def build_messages(graph: SceneGraph, rules: RuleSettings | None = None) -> list[dict[str, str]]:
    """The chat messages for one decision: system, few-shot pairs, current grounding."""
    rules = rules or RuleSettings()
    messages = [{"role": "system", "content": system_message(rules)}]
    for example, answer in examples():
        messages.append({"role": "user", "content": grounding_text(example)})
        messages.append({"role": "assistant", "content": json.dumps(answer)})
    messages.append({"role": "user", "content": grounding_text(graph)})
    return messages
