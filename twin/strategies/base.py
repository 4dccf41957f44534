"""The interface every herding strategy implements (the paper's method and the baselines).

The closed loop (``twin.rollout``) asks the task planner *what* to do next (grasp, herd, push,
check, release). For the motions it asks the strategy *how*: a strategy turns a motion request
(the observed scene, the target group, the arm's tool pose) into a concrete ``Herd`` or
``Push`` with a tooltip path in the table frame. A strategy may override the kind the task
planner proposed (``direct`` always pushes), so the baselines drop in without touching the
loop.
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
from planner.tasks.actions import Herd, Push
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
        tool_pose: the arm's tooltip pose ``[x, y, theta]`` (metres, radians) or None.
        step: how many motions the loop has executed so far.
    """

    kind: str
    arm: str
    scene: Scene
    group: Group
    tool_pose: np.ndarray | None = None
    step: int = 0


@dataclass(frozen=True)
class Motion:
    """A strategy's answer: the action to execute and what it was chosen from (for reports).

    Attributes:
        action: the ``Herd`` or ``Push`` to execute.
        candidates: the candidate trajectories considered, each (m, 2), table frame.
        selected: index of the chosen candidate, or None.
        refined: the MPC result behind ``action.path``, or None when not refined.
    """

    action: Herd | Push
    candidates: tuple[np.ndarray, ...] = ()
    selected: int | None = None
    refined: RefinedTrajectory | None = None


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
