"""The textual grounding of a knowledge graph: what an LLM reads about the current cell.

The text is deterministic (fixed order, fixed precision) so the same graph gives the same
prompt, which is what record/replay keys on.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.tasks.actions import ARMS
from planner.tasks.knowledge_graph import SceneGraph


def _xy(p: Sequence[float] | np.ndarray) -> str:
    return f"({float(p[0]):+.3f}, {float(p[1]):+.3f})"


def grounding_text(graph: SceneGraph) -> str:
    """Render ``graph`` as plain text (table frame, metres, cohesiveness as a fraction)."""
    g = graph.graph
    s = graph.state
    gate = g.nodes["gate"]
    lines = [
        "Cell (table frame, metres; x points toward the gate, y to the left).",
        f"Gate at {_xy(gate['position'])}, opening {gate['opening_m']:.3f} m; "
        "the box lies beyond it.",
    ]
    for arm in ARMS:
        if s.holds(arm):
            lines.append(f"The {arm} arm holds its T-tool.")
        else:
            lines.append(f"The {arm} arm is empty; its T-tool is on the {arm} rack.")
    lines.append(f"Particles seen on the table by the camera: {graph.particles_on_table}.")
    if graph.seen_initial is not None:
        lines.append(
            f"Estimated delivered (an estimate: first observation saw {graph.seen_initial} "
            f"on the table, minus those seen now): {graph.delivered_estimate}."
        )
    groups = graph.groups
    if groups:
        lines.append(f"Particle groups on the table (largest first): {len(groups)}.")
    else:
        lines.append("No particle group is visible on the table.")
    for grp in groups:
        label = " (main)" if grp.index == 0 else ""
        lines.append(
            f"- group {grp.index}{label}: {grp.particle_count} particles, centroid "
            f"{_xy(grp.centroid)}, {grp.distance_to_gate_m:.3f} m from the gate"
            f"{' (near the gate)' if grp.near_gate else ''}, cohesiveness "
            f"{grp.cohesiveness:.2f} (density {grp.density:.2f}, regularity "
            f"{grp.regularity:.2f}), {grp.side} side."
        )
    trajectories = graph.trajectories
    if trajectories:
        gi = graph.trajectories_group
        lines.append(
            f"Candidate trajectories (action tree) for group {gi}: {len(trajectories)}; "
            "trajectory_index picks one for a herd or push of that group."
        )
        for t in trajectories:
            via = " -> ".join(_xy(p) for p in t.points)
            rule = " (the rule's choice: starts at the most outlying particle)"
            lines.append(
                f"- trajectory {t.index}{rule if t.rule_choice else ''}: {len(t.points)} "
                f"waypoints {via} (gate), length {t.length_m:.3f} m."
            )
    if s.checked_on_table is None:
        check = "no check since the last herd/push" if s.steps else "no check yet"
    else:
        check = f"the last check counted {s.checked_on_table} particles on the table"
    lines.append(
        f"Task so far: {s.steps} actions, last action {s.last_action or 'none'}, "
        f"{s.herds} herds, {s.pushes} pushes; {check}."
    )
    if s.done:
        lines.append("The task is done.")
    return "\n".join(lines)
