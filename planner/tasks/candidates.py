"""The action tree's candidate trajectories of one group, for the knowledge graph.

The loop computes them before asking the task planner, so the graph (and the LLM prompt)
lists the k candidates (waypoints, length, the group they serve) and the decision's
``trajectory_index`` names the one to execute. ``rule_choice`` is the paper's rule
(:func:`planner.pipeline.select_candidate`: the candidate starting at the most outlying
farthest point), the index the rules answer and the motion pipeline would choose itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.action_tree import (
    TreeSettings,
    build_action_tree,
    candidate_trajectories,
    select_farthest_points,
)
from planner.errors import InvalidInput
from planner.geometry import as_points
from planner.workspace import Workspace


@dataclass(frozen=True, eq=False)
class CandidateSet:
    """The candidate trajectories of one group (table frame, metres).

    Attributes:
        group_index: index of the group they serve (the scene's groups, largest first).
        trajectories: k trajectories, each (m, 2) from a farthest point to the gate.
        rule_choice: index the paper's rule selects (0..k-1).
    """

    group_index: int
    trajectories: tuple[np.ndarray, ...]
    rule_choice: int

    def __post_init__(self) -> None:
        gi = self.group_index
        if isinstance(gi, bool) or not isinstance(gi, int | np.integer) or gi < 0:
            raise InvalidInput(f"group_index must be an integer >= 0, got {gi!r}")
        if not self.trajectories:
            raise InvalidInput("a candidate set needs at least one trajectory")
        trajs = []
        for j, t in enumerate(self.trajectories):
            pts = as_points(t, f"candidate trajectory {j}", min_points=2)
            pts.setflags(write=False)
            trajs.append(pts)
        object.__setattr__(self, "trajectories", tuple(trajs))
        rc = self.rule_choice
        if isinstance(rc, bool) or not isinstance(rc, int | np.integer):
            raise InvalidInput(f"rule_choice must be an integer, got {rc!r}")
        if not 0 <= rc < len(trajs):
            raise InvalidInput(f"rule_choice must be in 0..{len(trajs) - 1}, got {rc}")
        object.__setattr__(self, "group_index", int(gi))
        object.__setattr__(self, "rule_choice", int(rc))

    def __len__(self) -> int:
        return len(self.trajectories)

    @property
    def starts(self) -> np.ndarray:
        """(k, 2) start points."""
        return np.array([t[0] for t in self.trajectories])


def candidate_set(
    group: Any,
    workspace: Workspace,
    tree: TreeSettings | None = None,
    group_index: int = 0,
) -> CandidateSet:
    """The action tree's candidates for ``group`` exactly as the motion pipeline builds them
    (same farthest points, tree and shortest paths), so an index into them is an index into
    :func:`planner.pipeline.plan_motion`'s candidates.

    Raises:
        GateInsideGroup, InvalidInput, NoParticlesFound: the group admits no action tree.
    """
    from planner.pipeline import select_candidate  # pipeline imports MPC; keep it lazy

    ts = tree if tree is not None else TreeSettings()
    gate = workspace.gate
    points = select_farthest_points(group, gate, ts, workspace.tool_length_m)
    action_tree = build_action_tree(points, gate)
    trajectories = candidate_trajectories(action_tree)
    return CandidateSet(
        group_index, tuple(trajectories), select_candidate(action_tree, group, gate, ts)
    )


def path_length_m(points: Sequence[Sequence[float]] | np.ndarray) -> float:
    """Polyline length of (m, 2) points, metres."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
