"""The versioned few-shot prompt of the LLM task planner (the paper's prompt approach).

System message: the role, the Table II motion functions, their preconditions, the decision
rules with the configured thresholds, and the JSON answer schema. Then few-shot examples
(grounding -> answer), then the current grounding. Bump ``PROMPT_VERSION`` whenever the
text changes: recorded responses are keyed on the exact messages.
"""

from __future__ import annotations

import json
from typing import Any

from planner.tasks.grounding import grounding_text
from planner.tasks.knowledge_graph import SceneGraph
from planner.tasks.rules import RuleSettings

PROMPT_VERSION = "sheepdog-task/1"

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
- With several groups of {min_group} or more particles, herd the outlying group (farthest \
from the main group) first.
- Check after every push, and after a herd when {few} or fewer particles remain.

Answer with exactly one JSON object and nothing else:
{{"action": "grasp|herd|push|check|release|done", "arm": "left|right|null", \
"group_index": integer or null, "trajectory_index": integer or null, "reason": "short text"}}
group_index counts groups as listed (0 is the main group); trajectory_index picks one of the \
listed candidate trajectories (null lets the motion planner choose)."""

_EXAMPLES: tuple[tuple[str, dict[str, Any]], ...] = (
    (
        "The left arm is empty; its T-tool is on the left rack.\n"
        "The right arm is empty; its T-tool is on the right rack.\n"
        "Particles: 120 on the table, 0 in the box.\n"
        "- group 0 (main): 120 particles, centroid (-0.150, +0.060), 0.360 m from the gate, "
        "cohesiveness 0.31 (density 0.45, regularity 0.69), left side.\n"
        "Task so far: 0 actions, last action none, 0 herds, 0 pushes; no check yet.",
        {
            "action": "grasp",
            "arm": "left",
            "group_index": None,
            "trajectory_index": None,
            "reason": "no tool held; the main group is on the left side",
        },
    ),
    (
        "The left arm holds its T-tool.\n"
        "The right arm is empty; its T-tool is on the right rack.\n"
        "Particles: 120 on the table, 0 in the box.\n"
        "- group 0 (main): 120 particles, centroid (-0.150, +0.060), 0.360 m from the gate, "
        "cohesiveness 0.31 (density 0.45, regularity 0.69), left side.\n"
        "Task so far: 1 actions, last action grasp, 0 herds, 0 pushes; no check yet.",
        {
            "action": "herd",
            "arm": "left",
            "group_index": 0,
            "trajectory_index": None,
            "reason": "the main group is far from the gate and loose",
        },
    ),
    (
        "The left arm holds its T-tool.\n"
        "The right arm is empty; its T-tool is on the right rack.\n"
        "Particles: 9 on the table, 111 in the box.\n"
        "- group 0 (main): 9 particles, centroid (+0.120, -0.020), 0.082 m from the gate "
        "(near the gate), cohesiveness 0.58 (density 0.66, regularity 0.88), right side.\n"
        "Task so far: 9 actions, last action push, 7 herds, 1 pushes; "
        "no check since the last herd/push.",
        {
            "action": "check",
            "arm": None,
            "group_index": None,
            "trajectory_index": None,
            "reason": "check the progress after a push",
        },
    ),
    (
        "The left arm holds its T-tool.\n"
        "The right arm is empty; its T-tool is on the right rack.\n"
        "Particles: 0 on the table, 120 in the box.\n"
        "No particle group is visible on the table.\n"
        "Task so far: 12 actions, last action check, 8 herds, 2 pushes; "
        "the last check counted 0 particles on the table.",
        {
            "action": "release",
            "arm": "left",
            "group_index": None,
            "trajectory_index": None,
            "reason": "nothing left on the table",
        },
    ),
)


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
    for grounding, answer in _EXAMPLES:
        messages.append({"role": "user", "content": grounding})
        messages.append({"role": "assistant", "content": json.dumps(answer)})
    messages.append({"role": "user", "content": grounding_text(graph)})
    return messages
