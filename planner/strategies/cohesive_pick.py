"""Choosing a herd's candidate by the predicted cohesion of the pile after the stroke.

The paper's rule takes the candidate that starts at the most outlying farthest point. This
choice instead sweeps each candidate's herd segment (its first two waypoints, started
``standoff_m`` behind the farthest point and put through the same path rule as the executed
stroke, e.g. the edge keep-off) over every particle of the scene with the snowplough model
of ``planner.cohesion_predict`` and takes the one whose predicted main group is the most
cohesive; the rule's candidate is kept unless another beats it by more than ``margin``
(a fraction of cohesiveness). Table frame, metres.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from planner.cohesion_predict import predicted_cohesiveness
from planner.errors import InvalidInput, PlannerError
from planner.workspace import Workspace

PathRule = Callable[[np.ndarray], np.ndarray]


def herd_path(trajectory: np.ndarray, standoff_m: float, rule: PathRule | None) -> np.ndarray:
    """The herd segment of a candidate as the pipeline builds it before the MPC: waypoints
    0 and 1, the first moved ``standoff_m`` back along the segment, then ``rule``."""
    path = np.array(trajectory[:2], dtype=float)
    d = path[1] - path[0]
    n = float(np.linalg.norm(d))
    if standoff_m > 0 and n > 0:
        path[0] = path[0] - standoff_m * d / n
    return np.asarray(rule(path), dtype=float) if rule is not None else path


def pick_by_cohesion(
    candidates: Sequence[np.ndarray],
    rule_choice: int,
    particles: np.ndarray,
    ws: Workspace,
    *,
    margin: float = 0.0,
    standoff_m: float | None = None,
    path_rule: PathRule | None = None,
    harmonics: int = 5,
) -> tuple[int, list[float]]:
    """The candidate index to herd along and the predicted cohesiveness of each.

    Args:
        candidates: the action tree's trajectories, each (m >= 2, 2).
        rule_choice: the paper's rule's index, kept on ties and within ``margin``.
        particles: (n, 2) every particle on the table (the pile the stroke reshapes).
        ws: the cell (tool length, particle radius).
        margin: another candidate must predict more than this above the rule's (>= 0).
        standoff_m: start behind the farthest point (None = 2 particle radii, the
            pipeline's default).
        path_rule: the strategy's path rule (e.g. the edge keep-off), or None.
        harmonics: Fourier harmonics of the predicted contour.

    Raises:
        InvalidInput: no candidates, ``rule_choice`` out of range or a negative margin.
    """
    if not candidates:
        raise InvalidInput("no candidate trajectories to choose from")
    if not 0 <= rule_choice < len(candidates):
        raise InvalidInput(f"rule_choice must be in 0..{len(candidates) - 1}, got {rule_choice}")
    if not margin >= 0:
        raise InvalidInput(f"margin must be >= 0, got {margin!r}")
    r = ws.particle_radius_m
    standoff = 2 * r if standoff_m is None else standoff_m
    scores: list[float] = []
    for traj in candidates:
        try:
            path = herd_path(np.asarray(traj, dtype=float), standoff, path_rule)
            scores.append(predicted_cohesiveness(particles, path, ws.tool_length_m, r, harmonics))
        except PlannerError:
            scores.append(float("-inf"))
    best = int(np.argmax(scores))  # first of ties
    if scores[best] > scores[rule_choice] + margin:
        return best, scores
    return rule_choice, scores
