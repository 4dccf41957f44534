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
    box = "unknown" if graph.particles_in_box is None else str(graph.particles_in_box)
    lines.append(f"Particles: {graph.particles_on_table} on the table, {box} in the box.")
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
    starts = graph.trajectory_starts
    if graph.trajectory_count:
        gi = int(g.graph.get("trajectories_group", 0))
        lines.append(f"Candidate trajectories for group {gi}: {graph.trajectory_count}.")
        for j, start in enumerate(starts):
            lines.append(f"- trajectory {j} starts at {_xy(start)} and ends at the gate.")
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
