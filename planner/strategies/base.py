"""The interface every herding strategy implements (the paper's method and the baselines).

The closed loop (``planner.loop``) asks the task planner *what* to do next (grasp, herd, push,
check, release). For the motions it asks the strategy *how*: a strategy turns a motion request
(the observed scene, the target group, the arm's tool pose) into a :class:`Motion`: a herd
or push tooltip path in the table frame with the MPC result behind it. The stroke planner
(``planner.stroke.plan_stroke``) applies the geometry and safety rules and times it. A
strategy may override the kind the task planner proposed (``direct`` always pushes), so the
baselines drop in without touching the loop.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from planner.action_tree import TreeSettings
from planner.mpc import MPCRefiner, RefinedTrajectory
from planner.scene import Group, Scene
from planner.stroke.value import StrokeKind
from planner.tasks.actions import Arm
from planner.workspace import Workspace


@dataclass(frozen=True)
class StrategyContext:
    """What a strategy is built with (one per episode).

    Attributes:
        workspace: cell geometry, table frame, metres.
        refiner: the episode's MPC refiner (built once, warm-started across motions).
        tree: action-tree settings (farthest points k, cohesion threshold, spacing).
        params: strategy-specific parameters (see each strategy's docstring).
        rng: the episode's random generator, for strategies that randomise.
    """

    workspace: Workspace
    refiner: MPCRefiner
    tree: TreeSettings
    params: Mapping[str, Any] = field(default_factory=dict)
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))


@dataclass(frozen=True)
class MotionRequest:
    """One motion the loop needs.

    Attributes:
        kind: what the task planner proposed, ``"herd"`` or ``"push"``.
        arm: the arm that holds a tool.
        scene: the latest observation, table frame.
        group: the group to work on (``scene.groups[i]``).
        tool_pose: the arm's tooltip pose ``[x, y, theta]`` (metres, radians) when its tool
            is down on the table, else None.
        step: how many motions the loop has executed so far.
        run_on_m: a herd starting within this distance of ``tool_pose`` runs on from the
            tool without a lift, so its MPC refinement starts from the tool's pose (0: never).
        trajectory_index: the action-tree candidate the task planner chose (the rules by the
            paper's rule, the LLM by its answer, the VLM's start choice), None = the motion
            pipeline's own choice; strategies built on the action tree follow it.
    """

    kind: StrokeKind
    arm: Arm
    scene: Scene
    group: Group
    tool_pose: np.ndarray | None = None
    step: int = 0
    run_on_m: float = 0.0
    trajectory_index: int | None = None

    def run_on_start(self, path_start: np.ndarray) -> np.ndarray | None:
        """The MPC start ``[x, y, theta]`` for a herd whose path starts at ``path_start`` (2,):
        the tool's measured pose when the stroke will run on from it, else None."""
        pose = self.tool_pose
        if self.kind != "herd" or pose is None or self.run_on_m <= 0:
            return None
        near = float(np.linalg.norm(np.asarray(pose[:2]) - path_start)) <= self.run_on_m
        return np.asarray(pose, dtype=float) if near else None


@dataclass(frozen=True, eq=False)
class Motion:
    """A strategy's answer: the tooltip path to follow and what it was chosen from.

    Attributes:
        kind: ``"herd"`` or ``"push"``.
        arm: the arm the motion is planned for.
        path: (m, 2) tooltip waypoints, table frame, before the stroke rules.
        headings: (m,) heading per waypoint (radians), or None for the direction of travel.
        refined: the MPC result behind the path, or None when not refined.
        candidates: the candidate trajectories considered, each (m, 2), table frame.
        selected: index of the chosen candidate, or None.
        clear_walls: the path is unrefined: the stroke planner shifts the crossbar off walls.
        timed: ``path`` is the MPC's own trajectory, so its speeds time the stroke.
        touchdown: the stroke planner moves the touch-down point off the particles.
        edge_margin_m: the touch-down may not move the crossbar nearer the table's free
            edges than this (metres; 0 = no limit; ``planner.stroke.rules.clear_touchdown``).
    """

    kind: StrokeKind
    arm: Arm
    path: np.ndarray
    headings: np.ndarray | None = None
    refined: RefinedTrajectory | None = None
    candidates: tuple[np.ndarray, ...] = ()
    selected: int | None = None
    clear_walls: bool = False
    timed: bool = False
    touchdown: bool = False
    edge_margin_m: float = 0.0


class Strategy(ABC):
    """Base class of the herding strategies; one instance per episode."""

    name: ClassVar[str]

    def __init__(self, ctx: StrategyContext) -> None:
        self.ctx = ctx

    @abstractmethod
    def plan(self, request: MotionRequest) -> Motion:
        """The motion to execute for ``request``.

        Raises:
            planner.errors.PlannerError: the scene admits no motion (the loop records it and
                asks for a new observation).
        """
