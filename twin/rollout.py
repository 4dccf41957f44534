"""The closed loop in the twin: observe -> perceive -> task planner -> strategy -> MPC -> act.

Each iteration renders the top-down image, finds the particles on the table (from the image,
or the true state with ``ground_truth``), builds the scene and its knowledge graph, asks the
task planner for the next decision (rule-based by default), lets the strategy turn herd/push
decisions into a refined tool path, executes it in the twin and records what happened. It
ends when the task planner is done (a check found the table empty and the tool is back) or a
budget (actions, sim time) is spent.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planner.action_tree import TreeSettings
from planner.errors import InvalidInput, PlannerError
from planner.mpc import MPCRefiner, MPCSettings
from planner.tasks.actions import ARMS, Grasp
from planner.tasks.base import Decision, decision_to_action
from planner.tasks.factory import TaskPlannerSettings, make_task_planner, make_vision_check
from planner.tasks.knowledge_graph import observe
from planner.tasks.rules import RuleSettings
from planner.tasks.state import DONE, TaskState, apply_action
from twin.cell import CellConfig, HerdingCell
from twin.episode import (
    CLUSTER_MIN_PARTICLES,
    ActionRecord,
    EpisodeConfig,
    ObservationRecord,
    report_row,
)
from twin.errors import TwinError
from twin.perceive import Perceived, centres_from_image, perceive, table_region
from twin.scenarios import LAYOUTS
from twin.strategies import make_strategy
from twin.strategies.base import MotionRequest, StrategyContext

log = logging.getLogger(__name__)

TREE_THRESHOLD = 0.5
"""Cohesiveness below which the action tree targets the particles farthest from the group's
centroid (gathering) rather than from the gate (the paper's rule; params
``tree_cohesion_threshold`` overrides it)."""

WALL_CLEARANCE_M = 0.007
"""Tooltip and crossbar-end clearance from a wall's centre line: the gate walls are 1 cm thick,
so this leaves a 2 mm gap at the face, too narrow for a 13 mm candy to be pinched in."""

RULE_PARAM_PREFIX = "rules."
"""Episode params named ``rules.<field>`` set that field of the task planner's
``RuleSettings`` (e.g. ``sheepdog eval --param rules.clear_residue_first=false``)."""

MAX_REFUSALS = 3
"""Consecutive actions the cell may refuse before the episode stops (the world is unchanged by
a refusal, so the same decision would be refused again until the budget ran out)."""

MPC_DEADLINE_S = 10.0
"""Outer deadline of one refinement, only a safety net: the loop's MPC stops by iteration
count (sqpmethod, 25 iterations, no ipopt fallback), so episodes do not depend on machine load
and the same seed gives the same run on any number of workers."""


@dataclass(frozen=True)
class EpisodeResult:
    """Everything one episode produced: the report row and the records behind it."""

    row: dict[str, Any]
    observations: tuple[ObservationRecord, ...]
    actions: tuple[ActionRecord, ...]
    gate: np.ndarray
    H_table_pixel: np.ndarray


def choose_layout(seed: int, layout: str | None) -> str:
    """The scenario layout: the given one, else one drawn from the seed."""
    if layout is not None:
        return layout
    return LAYOUTS[int(np.random.default_rng([seed, 7]).integers(len(LAYOUTS)))]


def _record(cell: HerdingCell, obs: Any, seen: Perceived, keep_image: bool) -> ObservationRecord:
    scene = seen.scene
    image = obs.image if keep_image else None
    if scene is None or not scene.groups:
        nan = float("nan")
        return ObservationRecord(
            obs.sim_time_s, int(np.sum(obs.on_table)), int(np.sum(obs.in_box)),
            int(seen.centres.shape[0]), 0, 0, nan, nan, nan, nan, image=image,
        )  # fmt: skip
    main = scene.main_group
    c = main.cohesion
    return ObservationRecord(
        sim_time_s=obs.sim_time_s,
        on_table=int(np.sum(obs.on_table)),
        in_box=int(np.sum(obs.in_box)),
        seen=int(seen.centres.shape[0]),
        clusters=sum(1 for g in scene.groups if g.particle_count >= CLUSTER_MIN_PARTICLES),
        main_count=int(main.particle_count),
        density=float(c.density),
        regularity=float(c.regularity),
        cohesiveness=float(c.cohesiveness),
        centroid_gate_m=float(np.linalg.norm(main.centroid - cell.workspace.gate)),
        contour=np.asarray(main.contour),
        fourier=main.fourier.sample(64),
        particles=seen.centres,
        image=image,
    )


class EpisodeRunner:
    """Runs one episode; owns the twin, the refiner and the strategy for its duration."""

    def __init__(self, config: EpisodeConfig, cell_config: CellConfig | None = None) -> None:
        self.config = config
        self.layout = choose_layout(config.seed, config.layout)
        base = cell_config or CellConfig()
        self.cell_config = replace(
            base, mode=config.mode, camera_preset=config.camera, particle_kind=config.particle_kind
        )
        ws = self.cell_config.workspace
        params = dict(config.params)
        self.tree = TreeSettings(
            k=config.farthest_points,
            cohesion_threshold=float(params.get("tree_cohesion_threshold", TREE_THRESHOLD)),
            max_spacing_m=ws.tool_length_m,
        )
        self.refiner = MPCRefiner(
            MPCSettings(
                tool_length_m=ws.tool_length_m,
                clearance_m=WALL_CLEARANCE_M,
                fallback_solver=None,
                deadline_s=MPC_DEADLINE_S,
            )
        )
        self.rng = np.random.default_rng([config.seed, 11])
        ctx = StrategyContext(ws, self.refiner, self.tree, params, self.rng)
        self.strategy = make_strategy(config.strategy, ctx)
        self.task_settings = with_rule_params(config.task_settings or TaskPlannerSettings(), params)
        self.task_planner = make_task_planner(config.planner, self.task_settings)

    def _see(self, cell: HerdingCell, obs: Any) -> Perceived:
        ws = cell.workspace
        if self.config.ground_truth:
            centres = obs.particles[obs.on_table, :2]
        else:
            centres = centres_from_image(obs.image, cell.calibration, ws)
        return perceive(centres, ws, self.config.harmonics)

    def _check_count(self, obs: Any, seen: Perceived) -> int:
        """``check()``: particles left on the table, by the vision check on the image (its
        sensitive pass and optional VLM), or the true count with ``ground_truth``."""
        if self.config.ground_truth:
            return int(seen.centres.shape[0])
        return int(self.vision.check(obs.image).on_table)

    def run(self, progress: Callable[[int, int], None] | None = None) -> EpisodeResult:
        """Run the episode to the end and return its result.

        Args:
            progress: called with (particles in box, particles total) after each action.
        """
        cfg = self.config
        t0 = time.perf_counter()
        observations: list[ObservationRecord] = []
        actions: list[ActionRecord] = []
        stop_reason = "budget: actions"
        with HerdingCell(self.cell_config) as cell:
            obs, _ = cell.reset(
                seed=cfg.seed, options={"particles": cfg.particles, "layout": self.layout}
            )
            total = int(obs.particles.shape[0])
            state = TaskState()
            self.vision = make_vision_check(
                self.task_settings,
                H_table_pixel=cell.camera.H_table_pixel,
                workspace=cell.workspace,
                region=table_region(
                    cell.calibration,
                    cell.workspace,
                    (cell.camera.spec.height, cell.camera.spec.width),
                ),
            )
            obs = cell.observe(render=True)
            refusals = 0
            for _ in range(cfg.max_actions):
                seen = self._see(cell, obs)
                observations.append(_record(cell, obs, seen, cfg.record_frames))
                if cell.sim_time_s >= cfg.max_sim_time_s:
                    stop_reason = "budget: sim time"
                    break
                decision, state, records, obs, refused = self._act(cell, obs, seen, state, total)
                if decision.action == DONE:
                    stop_reason = "done"
                    break
                actions.extend(records)
                refusals = refusals + 1 if refused else 0
                if refused and refusals >= MAX_REFUSALS:
                    stop_reason = f"refused: {refused}"
                    break
                if progress is not None:
                    progress(int(np.sum(obs.in_box)), total)
            else:
                seen = self._see(cell, obs)
                observations.append(_record(cell, obs, seen, cfg.record_frames))
            in_box = int(np.sum(obs.in_box))
            sim_time = float(cell.sim_time_s)
            gate, H = cell.workspace.gate, np.asarray(cell.camera.H_table_pixel)
            effects = cell.effects.to_dict()
        row = report_row(
            cfg,
            observations,
            actions,
            particles_total=total,
            particles_in_box=in_box,
            sim_time_s=sim_time,
            wall_time_s=time.perf_counter() - t0,
            layout=self.layout,
            stop_reason=stop_reason,
        )
        row["camera_effects"] = effects
        return EpisodeResult(row, tuple(observations), tuple(actions), gate, H)

    def _act(
        self, cell: HerdingCell, obs: Any, seen: Perceived, state: TaskState, total: int
    ) -> tuple[Decision, TaskState, list[ActionRecord], Any, str | None]:
        """Decide, plan and execute one action (in ``arms`` mode handed to the other arm when
        only that arm's UR3 can execute the planned stroke).

        Returns:
            (decision, new task state, records of the executed actions, new observation,
            the cell's refusal message or None).
        """
        ws = cell.workspace
        in_box = int(np.sum(obs.in_box))
        scene = seen.scene
        graph = observe(
            scene if scene is not None else _EMPTY,
            ws,
            state,
            on_table=int(seen.centres.shape[0]),
            in_box=in_box,
        )
        decision = self.task_planner.decide(graph)
        state = graph.state
        if decision.action == DONE:
            return decision, state, [], obs, None
        motion = None
        if decision.action in ("herd", "push") and (scene is None or not scene.groups):
            decision = Decision("check", reason="nothing visible to move", source=decision.source)
        if decision.action in ("herd", "push") and scene is not None:
            gi = decision.group_index or 0
            group = scene.groups[min(gi, len(scene.groups) - 1)]
            request = MotionRequest(
                decision.action,
                str(decision.arm),
                scene,
                group,
                _tool_pose(obs, str(decision.arm)),
                state.herds + state.pushes,
            )
            try:
                motion = self.strategy.plan(request)
            except PlannerError as exc:
                log.warning("no motion for %s: %s", decision.action, exc)
                decision = Decision("check", reason=f"planning failed: {exc}", source="rules")
        action = motion.action if motion is not None else decision_to_action(decision)
        records: list[ActionRecord] = []
        try:
            if action.name in ("herd", "push") and cell.config.mode == "arms":
                action, state, obs = self._hand_over(cell, action, state, obs, total, records)
            check_count = None
            if action.name == "check":
                check_count = self._check_count(obs, seen)
            after = apply_action(action, state, check_count=check_count)  # validates first
            before_sim, in_box = cell.sim_time_s, int(np.sum(obs.in_box))
            cell.step(action)
        except TwinError as exc:  # e.g. a path no arm can reach (arms mode)
            log.warning("%s refused by the cell: %s", action.name, exc)
            return Decision("check", reason=f"refused: {exc}"), state, records, obs, str(exc)
        state = after
        obs = cell.observe(render=True)
        records.append(
            ActionRecord(
                action=action.name,
                arm=getattr(action, "arm", None),
                reason=decision.reason,
                source=decision.source,
                sim_time_s=cell.sim_time_s - before_sim,
                on_table_before=total - in_box,
                delivered=int(np.sum(obs.in_box)) - in_box,
                path=None if motion is None else np.asarray(motion.action.path),
                candidates=() if motion is None else motion.candidates,
                selected=None if motion is None else motion.selected,
                mpc_status=None
                if motion is None or motion.refined is None
                else motion.refined.status,
                mpc_solve_s=None
                if motion is None or motion.refined is None
                else float(motion.refined.solve_time_s),
            )
        )
        return decision, state, records, obs, None

    def _hand_over(
        self,
        cell: HerdingCell,
        action: Any,
        state: TaskState,
        obs: Any,
        total: int,
        records: list[ActionRecord],
    ) -> tuple[Any, TaskState, Any]:
        """``arms`` mode: when the chosen arm's UR3 cannot execute a herd/push stroke
        (``HerdingCell.stroke_refusal``: reach, joint limits, joint speeds) and another's
        can, that arm does the motion, taking its own tool from its rack first if it holds
        none (one recorded ``grasp``; the first arm keeps its tool, as tools go back only
        once a check found the table clear). Returns the (possibly reassigned) action, the
        state and the observation; a stroke no arm can execute is left for the cell to
        refuse. When the cell refuses the grasp, ``records`` is empty and nothing changed."""
        refusal = cell.stroke_refusal(action)
        if refusal is None:
            return action, state, obs
        able = [
            arm
            for arm in ARMS
            if arm != action.arm and cell.stroke_refusal(replace(action, arm=arm)) is None
        ]
        if not able:
            return action, state, obs
        other = next((arm for arm in able if state.holds(arm)), able[0])
        if not state.holds(other):
            grasp = Grasp(other)
            after = apply_action(grasp, state)  # validates before the cell moves
            before_sim, in_box = cell.sim_time_s, int(np.sum(obs.in_box))
            cell.step(grasp)
            state, obs = after, cell.observe(render=True)
            records.append(
                ActionRecord(
                    action="grasp",
                    arm=other,
                    reason=f"handing the {action.name} to the {other} arm: {refusal}",
                    source="rollout",
                    sim_time_s=cell.sim_time_s - before_sim,
                    on_table_before=total - in_box,
                    delivered=int(np.sum(obs.in_box)) - in_box,
                )
            )
        return replace(action, arm=other), state, obs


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


def _tool_pose(obs: Any, arm: str) -> np.ndarray | None:
    """The arm's tooltip pose [x, y, theta] from the observation, if it reports one."""
    pose = getattr(obs, "tool_poses", {}).get(arm)
    return None if pose is None else np.asarray(pose, dtype=float)[[0, 1, 3]]


class _EmptyScene:
    """A table-frame scene with no group (nothing seen on the table)."""

    groups: tuple = ()
    frame = "table"


_EMPTY = _EmptyScene()


def run_episode(
    seed: int,
    strategy: str = "herd",
    particles: int = 140,
    params: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """One episode's report row (the batch engine's task function).

    ``params`` may hold the ``EpisodeConfig`` fields (``layout``, ``mode``, ``harmonics``,
    ``farthest_points``, ``max_actions``, ``max_sim_time_s``, ``ground_truth``, ``planner``)
    and strategy parameters.
    """
    params = dict(params or {})
    fields = set(EpisodeConfig.__dataclass_fields__) - {"seed", "strategy", "particles", "params"}
    known = {k: params.pop(k) for k in list(params) if k in fields}
    config = EpisodeConfig(seed=seed, strategy=strategy, particles=particles, params=params,
                           **known)  # fmt: skip
    return EpisodeRunner(config).run().row
