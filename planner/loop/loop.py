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
from planner.loop.arms import ArmChooser
from planner.loop.protocol import (
    ExecutionRefused,
    Executor,
    ExecutorStopped,
    LoopAction,
    LoopObservation,
)
from planner.loop.recording import action_record, observation_record
from planner.loop.records import ActionRecord, ObservationRecord
from planner.scene import Group, Scene
from planner.strategies.base import Motion, MotionRequest, Strategy
from planner.stroke import Stroke, plan_stroke
from planner.stroke.rules import allowed_region, densify
from planner.tasks.actions import ARMS, Grasp
from planner.tasks.base import Decision, TaskPlanner, decision_to_action
from planner.tasks.candidates import CandidateSet, candidate_set
from planner.tasks.knowledge_graph import observe
from planner.tasks.rules import RulePlanner, RuleSettings, target_group
from planner.tasks.session import TaskSession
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


class Loop:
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

    # -- one step ----------------------------------------------------------------------------
    def candidates_for(self, scene: Scene | None) -> CandidateSet | None:
        """The action tree's candidates for the group the rules would work on (None when
        nothing is seen or the group has no tree, e.g. it encloses the gate)."""
        if scene is None or not scene.groups:
            return None
        probe = observe(scene, self.workspace, self.state)
        target = target_group(probe.groups, self._rule_settings())
        if target is None:
            return None
        try:
            return candidate_set(
                scene.groups[target.index], self.workspace, self.strategy.ctx.tree, target.index
            )
        except PlannerError as exc:
            log.info("no candidate trajectories for group %d: %s", target.index, exc)
            return None

    def _rule_settings(self) -> RuleSettings:
        """The rules' thresholds (an LLM planner's fallback rules): they pick the group whose
        candidates the graph lists."""
        planner = self.session.planner if self.session is not None else self.task_planner
        planner = getattr(planner, "fallback", planner)
        return planner.settings if isinstance(planner, RulePlanner) else RuleSettings()

    def decide(self, obs: LoopObservation, seen: Perceived) -> Decision:
        """The task planner's next decision for an observation (updates the task state).

        The knowledge graph holds only what perception and the task state know (particles
        seen, the first count seen, the candidates): never the executor's true counts."""
        scene = seen.scene
        self.candidates = self.candidates_for(scene)
        graph = observe(
            scene if scene is not None else _EMPTY,  # type: ignore[arg-type]
            self.workspace,
            self.state,
            on_table=int(seen.centres.shape[0]),
            candidates=self.candidates,
        )
        decision = self.task_planner.decide(graph)
        self.state = graph.state
        if self.session is not None:
            decision = self.session.choose_start(
                decision, self.candidates, obs.image, int(seen.centres.shape[0])
            )
        return decision

    def motion(self, decision: Decision, scene: Scene, obs: LoopObservation) -> Motion:
        """The strategy's motion for a herd/push decision.

        Raises:
            PlannerError: the scene admits no motion.
        """
        gi = decision.group_index or 0
        group: Group = scene.groups[min(gi, len(scene.groups) - 1)]
        arm = str(decision.arm)
        tool, s = obs.tool(arm), self.executor.settings
        down = tool.pose is not None and tool.holding and tool.down(s)
        request = MotionRequest(
            decision.action,  # type: ignore[arg-type]
            arm,  # type: ignore[arg-type]
            scene,
            group,
            tool.pose[[0, 1, 3]] if down and tool.pose is not None else None,
            self.state.herds + self.state.pushes,
            s.run_on_m,
            self._trajectory_index(decision, gi),
        )
        return self.strategy.plan(request)

    def _trajectory_index(self, decision: Decision, group_index: int) -> int | None:
        """The decision's candidate when it indexes this step's candidates of that group."""
        c, ti = self.candidates, decision.trajectory_index
        if c is None or ti is None or c.group_index != group_index or ti >= len(c):
            return None
        return ti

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
                decision, motion, stroke = self._plannable(decision, scene, obs)
                decision, motion, stroke = self._executable(decision, scene, obs, motion, stroke)
                self._planned = (motion, scene)
                return decision, seen, stroke
            except PlannerError as exc:
                log.warning("no motion for %s: %s", decision.action, exc)
                decision = Decision("check", reason=f"planning failed: {exc}", source="rules")
        return decision, seen, decision_to_action(decision)  # type: ignore[return-value]

    def _plannable(
        self, decision: Decision, scene: Scene, obs: LoopObservation
    ) -> tuple[Decision, Motion, Stroke]:
        """The decision's motion and stroke; a model's candidate that admits no stroke (e.g.
        its path leaves the region the tool may visit) gives way to the rule's candidate (a
        counted ``trajectory`` fallback), as a candidate the cell would refuse does.

        Raises:
            PlannerError: the rule's candidate (or a decision naming none) admits no stroke.
        """
        try:
            motion = self.motion(decision, scene, obs)
            return decision, motion, self.stroke(motion, scene, obs)
        except PlannerError as exc:
            c = self.candidates
            ti = self._trajectory_index(decision, decision.group_index or 0)
            if c is None or ti is None or ti == c.rule_choice:
                raise
            why = str(exc)
        ruled = self._to_rule_candidate(decision, ti, c.rule_choice, why)
        motion = self.motion(ruled, scene, obs)
        stroke = self.stroke(motion, scene, obs)
        log.warning("candidate %d admits no stroke, following the rule's %d", ti, c.rule_choice)
        if self.session is not None:
            self.session.recorder.note_fallback("trajectory", f"candidate {ti} refused: {why}")
        return ruled, motion, stroke

    def _executable(
        self, decision: Decision, scene: Scene, obs: LoopObservation, motion: Motion, stroke: Stroke
    ) -> tuple[Decision, Motion, Stroke]:
        """A model's candidate the cell would refuse for its arm, while it accepts the rule's
        candidate, gives way to the rule's (a counted ``trajectory`` fallback); anything else
        is kept as planned (the hand-over may still find an arm)."""
        c = self.candidates
        ti = self._trajectory_index(decision, decision.group_index or 0)
        if c is None or ti is None or ti == c.rule_choice:
            return decision, motion, stroke
        why = self.executor.refusal(stroke) or self._region_refusal(stroke)
        if why is None:
            return decision, motion, stroke
        ruled = self._to_rule_candidate(decision, ti, c.rule_choice, why)
        alt_motion = self.motion(ruled, scene, obs)
        alt = self.stroke(alt_motion, scene, obs)
        if self.executor.refusal(alt) is not None or self._region_refusal(alt) is not None:
            return decision, motion, stroke
        log.warning("candidate %d refused by the cell, following the rule's %d", ti, c.rule_choice)
        if self.session is not None:
            self.session.recorder.note_fallback("trajectory", f"candidate {ti} refused: {why}")
        return ruled, alt_motion, alt

    def _to_rule_candidate(self, decision: Decision, ti: int, rule: int, why: str) -> Decision:
        """``decision`` following the rule's candidate ``rule`` instead of the refused
        candidate ``ti`` (``why``); the caller records the fallback once it is taken."""
        return replace(
            decision,
            trajectory_index=rule,
            trajectory_source="rules",
            reason=f"{decision.reason} [candidate {ti} refused ({why}): the rule's candidate]",
        )

    def _region_refusal(self, stroke: Stroke) -> str | None:
        """Why the stroke's poses leave the region the tool may visit, or None (the check
        every executor applies before it moves)."""
        s = self.executor.settings
        xy = densify(np.asarray(stroke.poses)[:, :2], s.check_step_m)
        bad = ~allowed_region(xy, self.workspace, s.gate_entry_m)
        if not np.any(bad):
            return None
        p = xy[int(np.argmax(bad))]
        return f"the stroke leaves the allowed region at ({p[0]:.4f}, {p[1]:.4f}) m"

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
            ARMS,
        )
        chosen, why = chooser.executable(motion, stroke)
        if chosen.arm == stroke.arm or self.state.holds(chosen.arm):
            return chosen, obs
        grasp = Grasp(chosen.arm)
        after = apply_action(grasp, self.state)  # validates before the cell moves
        before = obs
        ex.execute(grasp)
        self.state = after
        reason = f"handing the {stroke.name} to the {chosen.arm} arm: {why}"
        decision = Decision("grasp", chosen.arm, reason=reason)
        return chosen, self._observe_after(grasp, decision, before, records, source="rollout")
