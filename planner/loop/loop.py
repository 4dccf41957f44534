"""The one loop: observe -> perceive -> decide -> plan stroke -> execute -> record.

``sheepdog demo``/``eval`` (the twin, kinematic or arms), ``sheepdog robot`` (the UR3s over
RTDE, or its dry run) and ``/v1/plan`` (one step, :meth:`Loop.plan`) run this code; only the
:class:`~planner.loop.protocol.Executor` differs. Each iteration perceives the latest
observation, asks the task planner for the next decision, lets the strategy turn a herd/push
decision into a motion, plans its executable stroke from the tool's measured state
(``planner.stroke.plan_stroke``) (those steps: ``planner.loop.plan_step``), hands it to the
arm that can execute it, executes it and records what happened (here). The observation taken
after an action is the next iteration's. Run values: ``planner.loop.settings``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import replace

from planner.camera_scene import Perceived
from planner.loop.arms import ArmChooser, fenced
from planner.loop.plan_step import StepPlanning
from planner.loop.protocol import (
    ExecutionRefused,
    Executor,
    ExecutorStopped,
    LoopAction,
    LoopObservation,
)
from planner.loop.recording import action_record, observation_record
from planner.loop.records import ActionRecord, ObservationRecord
from planner.loop.settings import MAX_REFUSALS, LoopResult, LoopSettings
from planner.scene import Scene
from planner.strategies.base import Motion, Strategy
from planner.stroke import Stroke
from planner.stroke.plan import all_particles
from planner.tasks.actions import ARMS, Grasp
from planner.tasks.base import Decision, TaskPlanner
from planner.tasks.candidates import CandidateSet
from planner.tasks.session import TaskSession
from planner.tasks.state import TaskState, apply_action
from planner.workspace import Workspace

log = logging.getLogger(__name__)

__all__ = ["MAX_REFUSALS", "Loop", "LoopResult", "LoopSettings", "Perceived", "observation_record"]


class Loop(StepPlanning):
    """One run of the loop over one executor.

    Args:
        executor: the cell (twin kinematic, twin arms, or the UR3s).
        workspace: the cell geometry.
        task_planner: decides the next action from the knowledge graph: a bare planner, or a
            :class:`~planner.tasks.session.TaskSession` (LLM/VLM with one step deadline; its
            VLM may choose the start among the candidates).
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
        task_planner: TaskPlanner | TaskSession,
        strategy: Strategy,
        see: Callable[[LoopObservation], Perceived],
        count: Callable[[LoopObservation, Perceived], int],
        settings: LoopSettings | None = None,
    ) -> None:
        self.executor = executor
        self.workspace = workspace
        self.task_planner = task_planner
        self.session = task_planner if isinstance(task_planner, TaskSession) else None
        self.strategy = strategy
        self.see = see
        self.count = count
        self.settings = settings or LoopSettings()
        self.state = TaskState()
        self._planned: tuple[Motion, Scene | None] | None = None
        self.candidates: CandidateSet | None = None

    # -- the run -----------------------------------------------------------------------------
    def run(self, progress: Callable[[LoopObservation], None] | None = None) -> LoopResult:
        """Run until the task planner is done, a budget is spent, the cell keeps refusing or
        the executor stops (``ExecutorStopped``: the actions executed so far are kept)."""
        cfg = self.settings
        observations: list[ObservationRecord] = []
        actions: list[ActionRecord] = []
        stop_reason = "budget: actions"
        try:
            obs = self.executor.observe()
        except ExecutorStopped as exc:
            return LoopResult((), (), f"stopped: {exc}", LoopObservation(0.0, None, None))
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
            records: list[ActionRecord] = []
            try:
                obs, refused = self._execute(decision, seen, action, obs, records)
            except ExecutorStopped as exc:
                actions.extend(records)
                stop_reason = f"stopped: {exc}"
                break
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

    def _observe_after(
        self, action: LoopAction, decision: Decision, before: LoopObservation,
        records: list[ActionRecord], source: str | None = None,
        candidates: CandidateSet | None = None,
    ) -> LoopObservation:  # fmt: skip
        """The observation after an executed action, recorded into ``records``; when the
        executor stops instead, the action is still recorded (as taking no time and
        delivering nothing: nothing was seen after it) and ExecutorStopped propagates."""
        try:
            obs = self.executor.observe()
        except ExecutorStopped as exc:
            decision = replace(decision, reason=f"{decision.reason} [no observation after: {exc}]")
            records.append(action_record(action, decision, before, before, source, candidates))
            raise
        records.append(action_record(action, decision, before, obs, source, candidates))
        return obs

    def _execute(
        self,
        decision: Decision,
        seen: Perceived,
        action: LoopAction,
        obs: LoopObservation,
        records: list[ActionRecord],
    ) -> tuple[LoopObservation, str | None]:
        """Hand over, execute and record (into ``records``) one action; (new observation,
        refusal).

        A ``check`` counts on the observation taken after the cell executed it (the cell
        lifts and parks every tool for it), never on the one before: a herd that ends with
        the tool down leaves its arm over the table, and a frame in which the arm hides the
        pile counted 0 (development seed 0, arms: released with 89 candies on the table)."""
        is_check = action.name == "check"
        try:
            if isinstance(action, Stroke):
                action, obs = self._hand_over(action, obs, records)
            # validated before the cell moves (a check's real count is taken after it)
            after = apply_action(action, self.state, check_count=0 if is_check else None)  # type: ignore[arg-type]
            before = obs
            self.executor.execute(action)
        except ExecutionRefused as exc:
            log.warning("%s refused by the cell: %s", action.name, exc)
            return obs, str(exc)
        obs = self._observe_after(action, decision, before, records, candidates=self.candidates)
        if is_check:
            after = apply_action(action, self.state, check_count=self.count(obs, self.see(obs)))  # type: ignore[arg-type]
        self.state = after
        return obs, None

    def _hand_over(
        self, stroke: Stroke, obs: LoopObservation, records: list[ActionRecord]
    ) -> tuple[Stroke, LoopObservation]:
        """The stroke for the arm that can execute it, taking that arm's tool from its rack
        first if it holds none (one recorded ``grasp``; the first arm keeps its tool); a
        stroke no arm can execute is slowed or replaced first (``ArmChooser.executable``)."""
        ex = self.executor
        assert self._planned is not None  # a stroke comes from plan()
        motion, scene = self._planned
        chooser = ArmChooser(
            lambda m: self.stroke(m, scene, obs),
            ex.refusal,
            self.state.holds,
            getattr(ex, "score", None),
            getattr(ex, "speed_fraction", None),
            self.settings.arm_options.arms,
        )
        chosen, why = chooser.executable(motion, stroke)
        if chosen.arm != stroke.arm and not self.state.holds(chosen.arm):
            reason = f"handing the {stroke.name} to the {chosen.arm} arm: {why}"
            obs = self._grasp(chosen.arm, reason, obs, records)
        if self.settings.arm_options.fence:
            return self._with_fence(chosen, scene, obs, records)
        return chosen, obs

    def _grasp(
        self, arm: str, reason: str, obs: LoopObservation, records: list[ActionRecord]
    ) -> LoopObservation:
        """Take ``arm``'s tool from its rack (a recorded ``grasp``, source ``rollout``)."""
        grasp = Grasp(arm)
        after = apply_action(grasp, self.state)  # validates before the cell moves
        before = obs
        self.executor.execute(grasp)
        self.state = after
        decision = Decision("grasp", arm, reason=reason)
        return self._observe_after(grasp, decision, before, records, source="rollout")

    def _with_fence(
        self, stroke: Stroke, scene: Scene | None, obs: LoopObservation,
        records: list[ActionRecord],
    ) -> tuple[Stroke, LoopObservation]:  # fmt: skip
        """``stroke`` with the idle arm's fence when it herds near an open edge and the cell
        accepts the fence (``planner.loop.arms.fenced``); the idle arm takes its tool first
        when it holds none (a recorded ``grasp``)."""
        idle = [a for a in ARMS if a != stroke.arm]
        if not idle:
            return stroke, obs
        ex = self.executor
        out = fenced(stroke, all_particles(scene), self.workspace, idle[0], ex.settings, ex.refusal)
        if out is None or out.fence is None:
            return stroke, obs
        if not self.state.holds(idle[0]):
            reason = f"the {idle[0]} arm fences the {out.fence.edge} edge"
            obs = self._grasp(idle[0], reason, obs, records)
        return out, obs
