"""From a particle group to a refined tool motion: farthest points -> action tree -> candidate
trajectories -> the chosen candidate's herd segment or push path -> MPC refinement.

This is what ``/v1/plan`` and the twin's closed loop call. Choices:

* **Selected candidate**: the one starting at the most outlying farthest point, i.e. the
  largest distance from the group centroid when the cohesiveness is below the threshold, else
  from the gate (the same score that chose the points; ties to the lower index). That particle
  is the one the paper's selection singles out as most in need of guidance.
* **Herd**: waypoints ``herd_step`` and ``herd_step + 1`` of the candidate (the paper's "two
  waypoints at a time"), refined with the paper's constant reference (``"segment"``).
* **Push**: the whole candidate to the gate, continued ``push_overshoot_m`` (default 4
  particle radii, about two particle diameters) through the opening along the gate direction
  so the particles in front of the crossbar cross the gate plane; refined with the
  time-indexed reference (``"path"``), which tracks a multi-segment path better than a
  constant one.
* **Gate alignment**: a push reaches the gate along the gate direction for its last
  ``gate_align_m`` (default 0.05 m): a waypoint on the gate's axis is inserted before the gate
  point, so the crossbar passes the opening square and centred, with a gap wider than a
  particle at each wall end (a crossbar end sweeping past a wall end at an angle pinches
  particles against it).
* **Stand-off**: the path's first point is moved back ``standoff_m`` (default 2 particle
  radii) against the first segment's direction, so the crossbar starts behind the outlying
  particle instead of on it. The candidates themselves are left as the tree gives them.
* **Start pose**: the given one, else at the path's first point heading along it.
* **Several groups**: :func:`plan_scene` orders the groups by the distance of their centroid
  from the gate (the outlying group first, ties to the larger group) and plans for the first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.action_tree import (
    ActionTree,
    TreeSettings,
    build_action_tree,
    candidate_trajectories,
    herd_segment,
    push_segment,
    select_farthest_points,
)
from planner.errors import InvalidAction, InvalidInput, NoParticlesFound
from planner.mpc import MPCRefiner, RefinedTrajectory
from planner.workspace import Workspace

ACTIONS = ("herd", "push")


@dataclass(frozen=True, eq=False)
class MotionPlan:
    """The planner's answer for one group (table frame, metres).

    Attributes:
        candidates: one (m, 2) trajectory per farthest point, each from the point to the gate.
        selected: index of the chosen candidate.
        path: (p, 2) the tooltip waypoints handed to the MPC (herd segment or push path).
        refined: the MPC's result for ``path`` (check ``refined.status``/``fallback``).
        action: ``"herd"`` or ``"push"``.
        tree: the action tree the candidates came from.
    """

    candidates: tuple[np.ndarray, ...]
    selected: int
    path: np.ndarray
    refined: RefinedTrajectory
    action: str
    tree: ActionTree


def select_candidate(tree: ActionTree, group: Any, gate: np.ndarray, settings: TreeSettings) -> int:
    """Index of the candidate starting at the most outlying farthest point (see module doc)."""
    low = float(group.cohesion.cohesiveness) < settings.cohesion_threshold
    ref = np.asarray(group.centroid, dtype=float) if low else gate
    score = np.linalg.norm(tree.farthest_points - ref, axis=1)
    return int(np.argmax(score))


def _with_standoff(path: np.ndarray, standoff_m: float) -> np.ndarray:
    out = path.copy()
    d = out[1] - out[0]
    n = float(np.linalg.norm(d))
    if standoff_m > 0 and n > 0:
        out[0] = out[0] - standoff_m * d / n
    return out


def align_to_gate(
    trajectory: np.ndarray, gate: np.ndarray, direction: np.ndarray, align_m: float
) -> np.ndarray:
    """The trajectory (ending at the gate) with a waypoint ``align_m`` before the gate on its
    axis, so its last run is straight along ``direction``. Waypoints that lie beyond that
    point (closer to the gate plane) are dropped.

    Raises:
        InvalidInput: a negative or non-finite ``align_m``.
    """
    if not (math.isfinite(align_m) and align_m >= 0):
        raise InvalidInput(f"gate_align_m must be a finite length >= 0, got {align_m!r}")
    if align_m == 0:
        return trajectory
    d = np.asarray(direction, dtype=float) / float(np.linalg.norm(direction))
    before = gate - align_m * d
    depth = (trajectory[:-1] - gate) @ d  # <= 0 on the table side
    keep = trajectory[:-1][depth < -align_m]
    if keep.shape[0] == 0:
        keep = trajectory[:1]
    return np.vstack([keep, before, gate])


def plan_motion(
    group: Any,
    workspace: Workspace,
    action: str,
    tree_settings: TreeSettings | None = None,
    refiner: MPCRefiner | None = None,
    start: object = None,
    *,
    herd_step: int = 0,
    push_overshoot_m: float | None = None,
    standoff_m: float | None = None,
    reference: str | None = None,
    clearance_m: float | None = None,
    gate_align_m: float = 0.05,
    selected: int | None = None,
    path_rule: Any = None,
) -> MotionPlan:
    """Plan one herd or push move for ``group`` in ``workspace``.

    Args:
        group: a ``planner.scene.Group`` (particles, centroid, cohesion, contour).
        workspace: the cell (gate, walls, tool length, particle radius).
        action: ``"herd"`` or ``"push"``.
        tree_settings: farthest-point settings (defaults: k = 5, threshold 0.5, spacing =
            the workspace's tool length).
        refiner: the MPC refiner to use (build one per worker and reuse it; a default one is
            built per call otherwise, which costs about a second).
        start: [x, y, theta] tooltip start pose; None = path start, heading along the path
            or, where that heading would put the tool within the clearance of a wall, the
            nearest heading that keeps it (the tool touches down there; ``free_heading``); or
            a callable taking the path (p, 2) and returning one of those.
        herd_step: which pair of waypoints a herd covers (0 = the first two).
        push_overshoot_m: distance beyond the gate for a push (None = 4 particle radii).
        standoff_m: how far behind the outlying particle the path starts (None = 2 radii).
        reference: MPC reference mode; None = ``"segment"`` for herd, ``"path"`` for push.
        clearance_m: wall clearance (None = the refiner's setting).
        gate_align_m: length of the push's final straight run along the gate direction.
        selected: the candidate to follow (the task planner's ``trajectory_index``); None =
            :func:`select_candidate`'s choice.
        path_rule: a callable taking the herd or push path (p, 2), after the stand-off, and
            returning the path to refine (e.g. ``planner.strategies.edges.keep_off_edges``);
            None = the path as it is.

    Raises:
        InvalidAction: an action other than herd or push, a herd step beyond the path, or
            ``selected`` out of the candidates' range.
        InvalidInput, NoParticlesFound: bad group, gate inside the group, bad start, ...
    """
    if action not in ACTIONS:
        raise InvalidAction(f"action must be one of {ACTIONS}, got {action!r}")
    ts = tree_settings if tree_settings is not None else TreeSettings()
    ref = refiner if refiner is not None else MPCRefiner()
    gate = workspace.gate
    r_p = workspace.particle_radius_m
    overshoot = 4 * r_p if push_overshoot_m is None else push_overshoot_m
    standoff = 2 * r_p if standoff_m is None else standoff_m
    if not (math.isfinite(standoff) and standoff >= 0):
        raise InvalidInput(f"standoff_m must be a finite length >= 0, got {standoff!r}")
    points = select_farthest_points(group, gate, ts, workspace.tool_length_m)
    tree = build_action_tree(points, gate)
    candidates = candidate_trajectories(tree)
    if selected is None:
        selected = select_candidate(tree, group, gate, ts)
    elif (
        isinstance(selected, bool)
        or not isinstance(selected, int)
        or not (0 <= selected < len(candidates))
    ):
        raise InvalidAction(
            f"selected must be a candidate index 0..{len(candidates) - 1}, got {selected!r}"
        )
    chosen = candidates[selected]
    if action == "herd":
        if not isinstance(herd_step, int) or not 0 <= herd_step <= chosen.shape[0] - 2:
            raise InvalidAction(
                f"herd_step must be 0..{chosen.shape[0] - 2} for this path, got {herd_step!r}"
            )
        path = herd_segment(chosen, herd_step)
    else:
        path = push_segment(
            align_to_gate(chosen, gate, workspace.gate_direction, gate_align_m),
            overshoot,
            workspace.gate_direction,
        )
    if action == "push" or herd_step == 0:
        path = _with_standoff(path, standoff)
    if path_rule is not None:
        path = np.asarray(path_rule(path), dtype=float)
    if callable(start):  # chosen from the path (e.g. the tool's pose when it runs on)
        start = start(path)
    if start is None:
        d = path[1] - path[0]
        start_pose: object = np.array([path[0, 0], path[0, 1], math.atan2(d[1], d[0])])
    else:
        start_pose = start  # validated by the refiner
    mode = reference if reference is not None else ("segment" if action == "herd" else "path")
    refined = ref.refine(
        path,
        start_pose,
        workspace.walls,
        clearance_m=clearance_m,
        reference=mode,
        free_heading=start is None,  # a made-up touch-down pose: its yaw is the tool's choice
    )
    path.setflags(write=False)
    return MotionPlan(
        candidates=tuple(candidates),
        selected=selected,
        path=path,
        refined=refined,
        action=action,
        tree=tree,
    )


def group_order(groups: Any, gate: np.ndarray) -> list[int]:
    """Group indices, outlying first: centroid farthest from the gate (ties: more particles)."""
    keys = [
        (
            -float(np.linalg.norm(np.asarray(g.centroid, dtype=float) - gate)),
            -g.particles.shape[0],
            i,
        )
        for i, g in enumerate(groups)
    ]
    return [k[2] for k in sorted(keys)]


def plan_scene(
    scene: Any,
    workspace: Workspace,
    action: str,
    tree_settings: TreeSettings | None = None,
    refiner: MPCRefiner | None = None,
    start: object = None,
    **kwargs: Any,
) -> MotionPlan:
    """:func:`plan_motion` for the outlying group of a ``planner.scene.Scene``.

    Raises:
        NoParticlesFound: the scene has no group.
    """
    groups = tuple(scene.groups)
    if not groups:
        raise NoParticlesFound("the scene has no particle group")
    first = group_order(groups, workspace.gate)[0]
    return plan_motion(groups[first], workspace, action, tree_settings, refiner, start, **kwargs)
