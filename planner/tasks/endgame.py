"""The end phase of an episode, as the rules see it: when it starts, and which straggler's
push sweeps the most (table frame, metres).

Once the main pile is in, the table holds stragglers of one to a few candies; each push
delivers one to three, and the push-then-check pairs of the paper's sequence made that
phase the most expensive of a scattered layout (development seed 38, arms: the last 20
candies took 40 of its 80 actions). :mod:`planner.tasks.rules` uses these to skip the checks
a visible group makes redundant and to choose the straggler whose push carries others.
"""

from __future__ import annotations

import numpy as np

from planner.tasks.knowledge_graph import GroupNode


def in_end_phase(on_table: int, seen_initial: int | None, fraction: float) -> bool:
    """Whether ``on_table`` is at most ``fraction`` of the first observation's count
    ``seen_initial`` (False when ``fraction`` is 0 or nothing was counted yet)."""
    if not fraction or not seen_initial:
        return False
    return on_table <= fraction * seen_initial


def sweep_cover(
    group: GroupNode, groups: tuple[GroupNode, ...], gate: np.ndarray, half_width_m: float
) -> int:
    """Particles a straight push of ``group`` to ``gate`` passes over: its own, plus those of
    every other group whose centroid lies ahead of ``group``'s (0 <= s <= the distance to
    the gate along the run) within ``half_width_m`` of the line (table frame, metres)."""
    x0, y0 = (float(v) for v in group.centroid)
    gx, gy = (float(v) for v in np.asarray(gate, dtype=float))
    length = float(np.hypot(gx - x0, gy - y0))
    if length == 0.0:
        return group.particle_count
    ux, uy = (gx - x0) / length, (gy - y0) / length
    total = group.particle_count
    for other in groups:
        if other.index == group.index:
            continue
        rx, ry = float(other.centroid[0]) - x0, float(other.centroid[1]) - y0
        s = rx * ux + ry * uy  # along the run
        lateral = abs(rx * uy - ry * ux)
        if 0.0 <= s <= length and lateral <= half_width_m:
            total += other.particle_count
    return total
