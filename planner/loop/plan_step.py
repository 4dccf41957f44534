"""One step of the loop without executing it: perceive -> decide -> motion -> stroke.

:class:`StepPlanning` is the part of :class:`~planner.loop.loop.Loop` that turns an
observation into the next action: the task planner's decision over the knowledge graph (with
the action tree's candidates), the strategy's motion for a herd/push, its executable stroke
from the arm's measured tool state (``planner.stroke.plan_stroke``), and the fall-back to the
rule's candidate when a model's candidate admits no stroke or the cell would refuse it. The
loop (``planner.loop.loop``) adds the run: executing, handing over, recording.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from planner.camera_scene import Perceived
from planner.errors import PlannerError
from planner.loop.arms import alternatives
from planner.loop.protocol import Executor, LoopAction, LoopObservation
from planner.loop.settings import LoopSettings
from planner.scene import Group, Scene
from planner.strategies.base import Motion, MotionRequest, Strategy
from planner.stroke import Stroke, plan_stroke
from planner.stroke.rules import allowed_region, densify
from planner.tasks.base import Decision, TaskPlanner, decision_to_action
from planner.tasks.candidates import CandidateSet, candidate_set
from planner.tasks.knowledge_graph import observe
from planner.tasks.rules import RulePlanner, RuleSettings, target_group
from planner.tasks.session import TaskSession
from planner.tasks.state import DONE, TaskState
from planner.workspace import Workspace

log = logging.getLogger(__name__)


class _EmptyScene:
    """A table-frame scene with no group (nothing seen on the table)."""

    groups: tuple = ()
    frame = "table"


_EMPTY = _EmptyScene()


class StepPlanning:
    """Deciding and planning one step (a mixin of :class:`~planner.loop.loop.Loop`, which
    sets these attributes)."""

    executor: Executor
    workspace: Workspace
    task_planner: TaskPlanner | TaskSession
    session: TaskSession | None
    strategy: Strategy
    see: Callable[[LoopObservation], Perceived]
    settings: LoopSettings
    state: TaskState
    _planned: tuple[Motion, Scene | None] | None
    candidates: CandidateSet | None

    # -- one step ----------------------------------------------------------------------------
    def candidates_for(self, scene: Scene | None) -> CandidateSet | None:
        """The action tree's candidates for the group the rules would work on (None when
        nothing is seen or the group has no tree, e.g. it encloses the gate)."""
        if scene is None or not scene.groups:
            return None
        probe = observe(scene, self.workspace, self.state)
        target = target_group(probe.groups, self._rule_settings(), probe.gate)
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
        decision = self._on_allowed_arm(self.task_planner.decide(graph))
        self.state = graph.state
        if self.session is not None:
            decision = self.session.choose_start(
                decision, self.candidates, obs.image, int(seen.centres.shape[0])
            )
        return decision

    def _on_allowed_arm(self, decision: Decision) -> Decision:
        """``decision`` with its arm replaced by the run's one arm when ``arms.only``
        restricts the run and the planner chose the other (e.g. a model's grasp)."""
        allowed = self.settings.arm_options.arms
        if decision.arm is None or decision.arm in allowed:
            return decision
        return replace(
            decision,
            arm=allowed[0],
            reason=f"{decision.reason} [the {decision.arm} arm is not used: arms.only]",
        )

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
        counted ``trajectory`` fallback), as a candidate the cell would refuse does; the
        rule's candidate that admits none gives way to an alternative (``_alternative_stroke``).

        Raises:
            PlannerError: no motion, or neither the motion nor any alternative admits a stroke.
        """
        planned: Motion | None = None
        try:
            planned = self.motion(decision, scene, obs)
            return decision, planned, self.stroke(planned, scene, obs)
        except PlannerError as exc:
            c = self.candidates
            ti = self._trajectory_index(decision, decision.group_index or 0)
            if c is None or ti is None or ti == c.rule_choice:
                if planned is None:
                    raise
                return decision, *self._alternative_stroke(planned, scene, obs, exc)
            why = str(exc)
        ruled = self._to_rule_candidate(decision, ti, c.rule_choice, why)
        motion = self.motion(ruled, scene, obs)
        try:
            stroke = self.stroke(motion, scene, obs)
        except PlannerError as exc:
            return ruled, *self._alternative_stroke(motion, scene, obs, exc)
        log.warning("candidate %d admits no stroke, following the rule's %d", ti, c.rule_choice)
        if self.session is not None:
            self.session.recorder.note_fallback("trajectory", f"candidate {ti} refused: {why}")
        return ruled, motion, stroke

    def _alternative_stroke(
        self, motion: Motion, scene: Scene, obs: LoopObservation, exc: PlannerError
    ) -> tuple[Motion, Stroke]:
        """The first of ``alternatives(motion)`` (the action tree's other candidate paths,
        then the crossbar turned half a turn) that admits a stroke, when ``motion``'s own
        does not (``exc``: e.g. its path leaves the region the tool may visit). Without it a
        herd whose chosen path cannot be planned became a check, again at every step: test
        seed 1006 (arms) spent 60 of its 80 actions so with 16 candies on the table.

        Raises:
            PlannerError: ``exc``, when no alternative admits a stroke either.
        """
        for alt in alternatives(motion):
            try:
                stroke = self.stroke(alt, scene, obs)
            except PlannerError:
                continue
            log.warning("the %s's path admits no stroke (%s); candidate %s is used",
                        motion.kind, exc, alt.selected)  # fmt: skip
            return alt, stroke
        raise exc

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
