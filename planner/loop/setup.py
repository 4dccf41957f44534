"""Building one run's planning side: action-tree settings, the MPC refiner, the strategy and
the task planner, from an episode's settings (shared by the twin's episodes and the robot)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planner.action_tree import TreeSettings
from planner.errors import InvalidInput
from planner.loop.arm_options import ArmOptions
from planner.mpc import MPCRefiner, MPCSettings
from planner.strategies import make_strategy
from planner.strategies.base import Strategy, StrategyContext
from planner.tasks.base import TaskPlanner
from planner.tasks.factory import TaskPlannerSettings, make_task_planner
from planner.tasks.rules import RuleSettings
from planner.workspace import Workspace

TREE_THRESHOLD = 0.5
"""Cohesiveness below which the action tree targets the particles farthest from the group's
centroid (gathering) rather than from the gate (the paper's rule; params
``tree_cohesion_threshold`` overrides it)."""

WALL_CLEARANCE_M = 0.007
"""Tooltip and crossbar-end clearance from a wall's centre line: the gate walls are 1 cm thick,
so this leaves a 2 mm gap at the face, too narrow for a 13 mm candy to be pinched in."""

RULE_PARAM_PREFIX = "rules."
"""Params named ``rules.<field>`` set that field of the task planner's ``RuleSettings``
(e.g. ``sheepdog eval --param rules.clear_residue_first=false``)."""

MPC_DEADLINE_S = 10.0
"""Outer deadline of one refinement, only a safety net: the loop's MPC stops by iteration
count (sqpmethod, 25 iterations, no ipopt fallback), so runs do not depend on machine load
and the same seed gives the same run on any number of workers."""


@dataclass(frozen=True)
class Planning:
    """The planning side of one run (one instance each: the strategy and refiner keep
    state across the run's motions)."""

    tree: TreeSettings
    refiner: MPCRefiner
    strategy: Strategy
    task_settings: TaskPlannerSettings
    task_planner: TaskPlanner


def loop_refiner(workspace: Workspace) -> MPCRefiner:
    """The loop's MPC refiner (iteration-bounded sqpmethod, no fallback solver)."""
    return MPCRefiner(
        MPCSettings(
            tool_length_m=workspace.tool_length_m,
            clearance_m=WALL_CLEARANCE_M,
            fallback_solver=None,
            deadline_s=MPC_DEADLINE_S,
        )
    )


def make_planning(
    workspace: Workspace,
    *,
    seed: int,
    strategy: str = "herd",
    planner: str = "rules",
    farthest_points: int = 5,
    params: Mapping[str, Any] | None = None,
    task_settings: TaskPlannerSettings | None = None,
) -> Planning:
    """The planning side for ``workspace``; ``params`` hold strategy parameters, the tree's
    ``tree_cohesion_threshold``, ``rules.<field>`` task-planner settings and ``arms.<field>``
    arm options (``planner.loop.arm_options``; ``arms.only`` makes that arm the rules' arm).

    Raises:
        InvalidInput: an unknown rule field or a bad value.
        planner.strategies.UnknownStrategy: an unknown strategy.
    """
    p = dict(params or {})
    tree = TreeSettings(
        k=farthest_points,
        cohesion_threshold=float(p.get("tree_cohesion_threshold", TREE_THRESHOLD)),
        max_spacing_m=workspace.tool_length_m,
    )
    refiner = loop_refiner(workspace)
    rng = np.random.default_rng([seed, 11])
    strat = make_strategy(strategy, StrategyContext(workspace, refiner, tree, p, rng))
    ts = with_arm_options(with_rule_params(task_settings or TaskPlannerSettings(), p), p)
    return Planning(tree, refiner, strat, ts, make_task_planner(planner, ts))


def with_rule_params(
    settings: TaskPlannerSettings, params: Mapping[str, Any]
) -> TaskPlannerSettings:
    """``settings`` with the ``rules.<field>`` entries of ``params`` applied to its rules.

    Raises:
        InvalidInput: an unknown rule field, or a value ``RuleSettings`` refuses.
    """
    changes = {
        k[len(RULE_PARAM_PREFIX) :]: v for k, v in params.items() if k.startswith(RULE_PARAM_PREFIX)
    }
    if not changes:
        return settings
    fields = set(RuleSettings.__dataclass_fields__)
    unknown = sorted(set(changes) - fields)
    if unknown:
        raise InvalidInput(f"unknown rule settings {unknown}; valid: {sorted(fields)}")
    return replace(settings, rules=replace(settings.rules, **changes))


def with_arm_options(
    settings: TaskPlannerSettings, params: Mapping[str, Any]
) -> TaskPlannerSettings:
    """``settings`` with the rules' ``default_arm`` set to the one arm ``arms.only`` names
    (the rules grasp and herd with it; the loop never hands a stroke to the other).

    Raises:
        InvalidInput: a bad ``arms.`` param, or ``rules.default_arm`` naming the other arm.
    """
    only = ArmOptions.from_params(params).only
    if only is None:
        return settings
    current = settings.rules.default_arm
    if current is not None and current != only:
        raise InvalidInput(f"rules.default_arm={current!r} contradicts arms.only={only!r}")
    return replace(settings, rules=replace(settings.rules, default_arm=only))
