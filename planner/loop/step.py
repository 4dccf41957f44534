"""One step of the loop without an executor, for the service's ``/v1/plan``: the same
decide -> motion -> stroke code as :class:`~planner.loop.Loop`, with both tools held."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from planner.action_tree import TreeSettings
from planner.loop.loop import Loop, Perceived
from planner.loop.protocol import LoopAction, LoopObservation
from planner.mpc import MPCRefiner
from planner.scene import Scene
from planner.strategies import make_strategy
from planner.strategies.base import StrategyContext
from planner.stroke.value import Stroke, StrokeSettings
from planner.tasks.actions import ARMS
from planner.tasks.base import Decision
from planner.tasks.rules import RulePlanner
from planner.tasks.state import TaskState
from planner.workspace import Workspace


class _NoExecutor:
    """Plans only: the loop's one step never executes."""

    def __init__(self, settings: StrokeSettings) -> None:
        self.settings = settings

    def observe(self) -> LoopObservation:  # pragma: no cover - never called by one step
        raise NotImplementedError("one step of the loop does not observe")

    def refusal(self, stroke: Stroke) -> str | None:  # pragma: no cover
        return None

    def execute(self, action: LoopAction) -> None:  # pragma: no cover
        raise NotImplementedError("one step of the loop does not execute")


def one_step_loop(
    workspace: Workspace,
    refiner: MPCRefiner,
    tree: TreeSettings,
    start: np.ndarray | None = None,
    settings: StrokeSettings | None = None,
) -> tuple[Loop, LoopObservation]:
    """A loop (herd strategy, rule planner, both tools held) and the observation of a cell
    whose tools are down at ``start`` [x, y, theta] (the refinement's start) or unknown.

    With a start every herd runs on from it (the MPC starts there), as the service's
    ``start`` always meant."""
    s = settings or StrokeSettings()
    if start is not None:
        s = replace(s, run_on_m=1e3)
    strategy = make_strategy("herd", StrategyContext(workspace, refiner, tree))

    def see(obs: LoopObservation) -> Perceived:  # pragma: no cover - scenes are given
        raise NotImplementedError

    loop = Loop(_NoExecutor(s), workspace, RulePlanner(), strategy, see, lambda o, p: 0)
    loop.state = TaskState(holding=tuple(ARMS))
    poses = {}
    if start is not None:
        x, y, th = (float(v) for v in np.asarray(start, dtype=float).reshape(3))
        poses = {arm: np.array([x, y, s.work_z_m, th]) for arm in ARMS}
    obs = LoopObservation(0.0, None, None, poses, {arm: True for arm in ARMS})
    return loop, obs


def decide_step(loop: Loop, scene: Scene, obs: LoopObservation) -> Decision:
    """The loop's herd/push decision for ``scene``: anything else (e.g. a check) becomes
    herding the main group, as the service plans one motion."""
    n = int(sum(g.particle_count for g in scene.groups))
    decision = loop.decide(obs, Perceived(scene, np.zeros((n, 2))))
    arm = decision.arm or ARMS[0]
    if decision.action in ("herd", "push"):
        index = decision.group_index or 0
        index = index if index < len(scene.groups) else 0
        return replace(decision, arm=arm, group_index=index)
    return Decision("herd", arm, 0, reason=decision.reason, source=decision.source)
