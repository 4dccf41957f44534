"""The one loop: observe -> perceive -> decide -> plan stroke -> execute -> record.

``sheepdog demo``/``eval`` (the twin, kinematic or arms), ``sheepdog robot`` (the UR3s over
RTDE, or its dry run) and ``/v1/plan`` (one step, :meth:`Loop.plan`) run this code; only the
:class:`~planner.loop.protocol.Executor` differs. Each iteration perceives the latest
observation, asks the task planner for the next decision, lets the strategy turn a herd/push
decision into a motion, plans its executable stroke from the tool's measured state
(``planner.stroke.plan_stroke``), hands it to the arm that can execute it, executes it and
records what happened. The observation taken after an action is the next iteration's.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from planner.errors import PlannerError
from planner.loop.arms import alternatives, choose_arm
from planner.loop.protocol import ExecutionRefused, Executor, LoopAction, LoopObservation
from planner.loop.records import CLUSTER_MIN_PARTICLES, ActionRecord, ObservationRecord
from planner.scene import Group, Scene
from planner.strategies.base import Motion, MotionRequest, Strategy
from planner.stroke import Stroke, plan_stroke
from planner.tasks.actions import ARMS, Grasp
from planner.tasks.base import Decision, TaskPlanner, decision_to_action
from planner.tasks.knowledge_graph import observe
from planner.tasks.state import DONE, TaskState, apply_action
from planner.workspace import Workspace

log = logging.getLogger(__name__)

MAX_REFUSALS = 3
"""Consecutive actions the cell may refuse before the loop stops (the world is unchanged by a
refusal, so the same decision would be refused again until the budget ran out)."""


@dataclass(frozen=True)
class Perceived:
    """One perception result: the scene (None when nothing is on the table) and the centres
    (n, 2) of the particles seen on the table, table frame, metres."""

    scene: Scene | None
    centres: np.ndarray


@dataclass(frozen=True)
class LoopSettings:
    """Budgets and rules of one run.

    Attributes:
        max_actions: iterations (decisions) at most.
        max_time_s: the executor's clock budget, seconds.
        clearance_m: crossbar-end clearance from the walls on unrefined paths.
        record_frames: keep each observation's image in its record.
    """

    max_actions: int = 80
    max_time_s: float = 900.0
    clearance_m: float = 0.007
    record_frames: bool = False


@dataclass(frozen=True)
class LoopResult:
    """What a run produced."""

    observations: tuple[ObservationRecord, ...]
    actions: tuple[ActionRecord, ...]
    stop_reason: str
    last: LoopObservation


class _EmptyScene:
    """A table-frame scene with no group (nothing seen on the table)."""

    groups: tuple = ()
    frame = "table"


_EMPTY = _EmptyScene()


def observation_record(
    obs: LoopObservation, seen: Perceived, workspace: Workspace, keep_image: bool
) -> ObservationRecord:
    """The record of one observation (true counts when the executor knows them, else the
    perceived ones)."""
    scene = seen.scene
    image = obs.image if keep_image else None
    n_seen = int(seen.centres.shape[0])
    on_table = n_seen if obs.on_table is None else int(obs.on_table)
    in_box = 0 if obs.in_box is None else int(obs.in_box)
    if scene is None or not scene.groups:
        nan = float("nan")
        return ObservationRecord(
            obs.time_s, on_table, in_box, n_seen, 0, 0, nan, nan, nan, nan, image=image
        )
    main = scene.main_group
    c = main.cohesion
    return ObservationRecord(
        sim_time_s=obs.time_s,
        on_table=on_table,
        in_box=in_box,
        seen=n_seen,
        clusters=sum(1 for g in scene.groups if g.particle_count >= CLUSTER_MIN_PARTICLES),
        main_count=int(main.particle_count),
        density=float(c.density),
        regularity=float(c.regularity),
        cohesiveness=float(c.cohesiveness),
        centroid_gate_m=float(np.linalg.norm(main.centroid - workspace.gate)),
        contour=np.asarray(main.contour),
        fourier=main.fourier.sample(64),
        particles=seen.centres,
        image=image,
    )


class Loop:
    """One run of the loop over one executor.

    Args:
        executor: the cell (twin kinematic, twin arms, or the UR3s).
        workspace: the cell geometry.
        task_planner: decides the next action from the knowledge graph.
        strategy: turns herd/push decisions into motions.
        see: perceives an observation (image -> centres -> scene, or the true centres).
        count: ``check()``: particles left on the table for an observation.
        settings: budgets.
        total: particles in the scenario when known (the report's total), else None.
    """

    def __init__(
        self,
        executor: Executor,
        workspace: Workspace,
        task_planner: TaskPlanner,
        strategy: Strategy,
        see: Callable[[LoopObservation], Perceived],
        count: Callable[[LoopObservation, Perceived], int],
        settings: LoopSettings | None = None,
    ) -> None:
        self.executor = executor
        self.workspace = workspace
        self.task_planner = task_planner
        self.strategy = strategy
        self.see = see
        self.count = count
        self.settings = settings or LoopSettings()
        self.state = TaskState()
        self._planned: tuple[Motion, Scene | None] | None = None

    # -- one step ----------------------------------------------------------------------------
    def decide(self, obs: LoopObservation, seen: Perceived) -> Decision:
        """The task planner's next decision for an observation (updates the task state)."""
        scene = seen.scene
        graph = observe(
            scene if scene is not None else _EMPTY,  # type: ignore[arg-type]
            self.workspace,
            self.state,
            on_table=int(seen.centres.shape[0]),
            in_box=int(obs.in_box or 0),
        )
        decision = self.task_planner.decide(graph)
        self.state = graph.state
        return decision

    def motion(self, decision: Decision, scene: Scene, obs: LoopObservation) -> Motion:
        """The strategy's motion for a herd/push decision.

        Raises:
            PlannerError: the scene admits no motion.
        """
        gi = decision.group_index or 0
        group: Group = scene.groups[min(gi, len(scene.groups) - 1)]
        arm = str(decision.arm)
        pose = obs.tool(arm).pose
        request = MotionRequest(
            decision.action,  # type: ignore[arg-type]
            arm,  # type: ignore[arg-type]
            scene,
            group,
            None if pose is None else pose[[0, 1, 3]],
            self.state.herds + self.state.pushes,
        )
        return self.strategy.plan(request)

    def stroke(self, motion: Motion, scene: Scene | None, obs: LoopObservation) -> Stroke:
        """The executable stroke for a motion, from the arm's measured tool state."""
        s = self.strategy.ctx.refiner.settings
        return plan_stroke(
            motion,
            scene,
            obs.tool(motion.arm),
            self.workspace,
            self.executor.settings,
            clearance_m=self.settings.clearance_m,
            mpc_dt_s=s.dt_s,
        )

    def plan(self, obs: LoopObservation) -> tuple[Decision, Perceived, LoopAction | None]:
        """One step without executing it: (decision, perception, the action to execute or
        None when the task is done). A herd/push that cannot be planned becomes a check."""
        seen = self.see(obs)
        decision = self.decide(obs, seen)
        if decision.action == DONE:
            return decision, seen, None
        scene = seen.scene
        if decision.action in ("herd", "push") and (scene is None or not scene.groups):
            decision = Decision("check", reason="nothing visible to move", source=decision.source)
        if decision.action in ("herd", "push") and scene is not None:
            try:
                motion = self.motion(decision, scene, obs)
                self._planned = (motion, scene)
                return decision, seen, self.stroke(motion, scene, obs)
            except PlannerError as exc:
                log.warning("no motion for %s: %s", decision.action, exc)
                decision = Decision("check", reason=f"planning failed: {exc}", source="rules")
        return decision, seen, decision_to_action(decision)  # type: ignore[return-value]

    # -- the run -----------------------------------------------------------------------------
    def run(self, progress: Callable[[LoopObservation], None] | None = None) -> LoopResult:
        """Run until the task planner is done, a budget is spent or the cell keeps refusing."""
        cfg = self.settings
        observations: list[ObservationRecord] = []
        actions: list[ActionRecord] = []
        stop_reason = "budget: actions"
        obs = self.executor.observe()
        refusals = 0
        for _ in range(cfg.max_actions):
            if obs.time_s >= cfg.max_time_s:
                observations.append(self._record(obs))
                stop_reason = "budget: sim time"
                break
            decision, seen, action = self.plan(obs)
            observations.append(observation_record(obs, seen, self.workspace, cfg.record_frames))
            if action is None:
                stop_reason = "done"
                break
            records, obs, refused = self._execute(decision, seen, action, obs)
            actions.extend(records)
            refusals = refusals + 1 if refused else 0
            if refused and refusals >= MAX_REFUSALS:
                stop_reason = f"refused: {refused}"
                break
            if progress is not None:
                progress(obs)
        else:
            observations.append(self._record(obs))
        return LoopResult(tuple(observations), tuple(actions), stop_reason, obs)

    def _record(self, obs: LoopObservation) -> ObservationRecord:
        return observation_record(obs, self.see(obs), self.workspace, self.settings.record_frames)

    def _execute(
        self, decision: Decision, seen: Perceived, action: LoopAction, obs: LoopObservation
    ) -> tuple[list[ActionRecord], LoopObservation, str | None]:
        """Hand over, execute and record one action; (records, new observation, refusal)."""
        records: list[ActionRecord] = []
        try:
            if isinstance(action, Stroke):
                action, obs = self._hand_over(action, obs, records)
            check_count = self.count(obs, seen) if action.name == "check" else None
            after = apply_action(action, self.state, check_count=check_count)  # type: ignore[arg-type]
            before = obs
            self.executor.execute(action)
        except ExecutionRefused as exc:
            log.warning("%s refused by the cell: %s", action.name, exc)
            return records, obs, str(exc)
        self.state = after
        obs = self.executor.observe()
        records.append(_action_record(action, decision, before, obs))
        return records, obs, None

    def _hand_over(
        self, stroke: Stroke, obs: LoopObservation, records: list[ActionRecord]
    ) -> tuple[Stroke, LoopObservation]:
        """The stroke for the arm that can execute it, taking that arm's tool from its rack
        first if it holds none (one recorded ``grasp``; the first arm keeps its tool)."""
        ex = self.executor
        assert self._planned is not None  # a stroke comes from plan()
        motion, scene = self._planned

        def replan(arm: str) -> Stroke:
            return self.stroke(replace(motion, arm=arm), scene, obs)  # type: ignore[arg-type]

        score = getattr(ex, "score", None)
        chosen, why = choose_arm(stroke, replan, ex.refusal, ARMS, self.state.holds, score)
        if why is not None and chosen.arm == stroke.arm and ex.refusal(chosen) is not None:
            for alt in alternatives(motion):  # no arm can: other candidates, turned crossbar
                try:
                    first = self.stroke(alt, scene, obs)  # type: ignore[arg-type]
                    alt_chosen, _ = choose_arm(
                        first,
                        lambda arm, m=alt: self.stroke(replace(m, arm=arm), scene, obs),  # type: ignore[misc]
                        ex.refusal, ARMS, self.state.holds, score,
                    )  # fmt: skip
                except PlannerError:
                    continue
                if ex.refusal(alt_chosen) is None:
                    log.info("no arm can execute the %s; an alternative path is used", stroke.name)
                    chosen, why = alt_chosen, f"{why}; replaced by an alternative path"
                    break
        if chosen.arm == stroke.arm or self.state.holds(chosen.arm):
            return chosen, obs
        grasp = Grasp(chosen.arm)
        after = apply_action(grasp, self.state)  # validates before the cell moves
        before = obs
        ex.execute(grasp)
        self.state, obs = after, ex.observe()
        reason = f"handing the {stroke.name} to the {chosen.arm} arm: {why}"
        records.append(
            _action_record(
                grasp, Decision("grasp", chosen.arm, reason=reason), before, obs, source="rollout"
            )  # fmt: skip
        )
        return chosen, obs


def _action_record(
    action: LoopAction,
    decision: Decision,
    before: LoopObservation,
    after: LoopObservation,
    source: str | None = None,
) -> ActionRecord:
    in_before = int(before.in_box or 0)
    total = before.particles_total
    on_before = before.on_table if total is None else total - in_before
    common = {
        "action": action.name,
        "arm": getattr(action, "arm", None),
        "reason": decision.reason,
        "source": source or decision.source,
        "sim_time_s": after.time_s - before.time_s,
        "on_table_before": int(on_before) if on_before is not None else 0,
        "delivered": int(after.in_box or 0) - in_before,
    }
    if not isinstance(action, Stroke):
        return ActionRecord(**common)  # type: ignore[arg-type]
    return ActionRecord(
        **common,  # type: ignore[arg-type]
        path=np.asarray(action.path),
        candidates=action.candidates,
        selected=action.selected,
        mpc_status=action.mpc_status,
        mpc_solve_s=action.mpc_solve_s,
        duration_s=action.duration_s,
        lifted=action.lifted,
        timed_by_mpc=action.timed_by_mpc,
        stroke_poses=np.asarray(action.poses),
        stroke_times=np.asarray(action.times),
    )
