"""The one loop over a fake executor (pure: no twin): what the executor receives is the
planned stroke, refused strokes go to the arm that can execute them, and a cell that keeps
refusing ends the run."""

from __future__ import annotations

import numpy as np

from planner.loop import ExecutionRefused, Loop, LoopObservation, LoopSettings, Perceived
from planner.loop.setup import make_planning
from planner.scene import scene_from_particles
from planner.stroke import Stroke, StrokeSettings
from planner.tasks.actions import Grasp, Release
from planner.workspace import default_workspace

WS = default_workspace()
PILE = np.array([[-0.2 + 0.014 * i, 0.1 + 0.014 * j] for i in range(5) for j in range(4)])


class FakeExecutor:
    """A cell whose particles never move; records what it is asked to execute."""

    def __init__(self, refuse_arms: tuple[str, ...] = ()) -> None:
        self.settings = StrokeSettings()
        self.refuse_arms = refuse_arms
        self.executed: list[object] = []
        self.holding = {"left": False, "right": False}
        self.t = 0.0

    def observe(self) -> LoopObservation:
        return LoopObservation(
            time_s=self.t, image=None, H_table_pixel=None, holding=dict(self.holding),
            on_table=PILE.shape[0], in_box=0, true_centres=PILE, particles_total=PILE.shape[0],
        )  # fmt: skip

    def refusal(self, stroke: Stroke) -> str | None:
        return f"{stroke.arm} arm cannot reach" if stroke.arm in self.refuse_arms else None

    def execute(self, action: object) -> None:
        if isinstance(action, Stroke) and action.arm in self.refuse_arms:
            raise ExecutionRefused(f"{action.arm} arm cannot reach")
        if isinstance(action, Grasp | Release):
            self.holding[action.arm] = isinstance(action, Grasp)
        self.executed.append(action)
        self.t += getattr(action, "duration_s", 0.0)


def _loop(executor: FakeExecutor, max_actions: int) -> Loop:
    planning = make_planning(WS, seed=0)

    def see(obs: LoopObservation) -> Perceived:
        return Perceived(scene_from_particles(obs.true_centres, WS.particle_radius_m), PILE)

    def count(obs: LoopObservation, seen: Perceived) -> int:
        return int(seen.centres.shape[0])

    settings = LoopSettings(max_actions=max_actions)
    return Loop(executor, WS, planning.task_planner, planning.strategy, see, count, settings)


def test_the_executor_gets_the_planned_stroke_and_the_record_keeps_it():
    ex = FakeExecutor()
    result = _loop(ex, 3).run()
    kinds = [a.action for a in result.actions]
    assert kinds[0] == "grasp" and set(kinds[1:]) <= {"herd", "push"}
    strokes = [a for a in ex.executed if isinstance(a, Stroke)]
    records = [a for a in result.actions if a.action in ("herd", "push")]
    assert strokes and len(strokes) == len(records)
    for stroke, rec in zip(strokes, records, strict=True):
        np.testing.assert_array_equal(rec.stroke_poses, stroke.poses)
        np.testing.assert_array_equal(rec.stroke_times, stroke.times)
        assert rec.duration_s == stroke.duration_s and rec.lifted == stroke.lifted
        assert rec.mpc_status == stroke.mpc_status and rec.arm == stroke.arm
    assert len(result.observations) == len(result.actions) + 1  # the last one too


def test_a_stroke_the_first_arm_cannot_execute_goes_to_the_other_arm():
    first = _loop(FakeExecutor(), 2).run().actions[0].arm
    other = "right" if first == "left" else "left"
    ex = FakeExecutor(refuse_arms=(first,))
    result = _loop(ex, 2).run()
    trace = [(a.action, a.arm, a.source) for a in result.actions]
    assert trace[0][:2] == ("grasp", first)
    assert trace[1] == ("grasp", other, "rollout") and trace[2][1] == other
    assert f"{first} arm cannot reach" in result.actions[1].reason


def test_a_cell_that_keeps_refusing_ends_the_run():
    ex = FakeExecutor(refuse_arms=("left", "right"))
    result = _loop(ex, 20).run()
    assert result.stop_reason.startswith("refused:")
    assert [a.action for a in result.actions] == ["grasp"]


def test_a_model_candidate_that_admits_no_stroke_gives_way_to_the_rule_candidate():
    from dataclasses import replace

    from planner.errors import InvalidInput

    loop = _loop(FakeExecutor(), 2)
    rules, named = loop.task_planner, []

    class Naming:  # a model naming the candidate after the rule's choice
        def decide(self, graph):
            d, c = rules.decide(graph), loop.candidates
            if d.action in ("herd", "push") and c is not None and len(c) >= 2:
                named.append(((c.rule_choice + 1) % len(c), c.rule_choice))
                d = replace(d, trajectory_index=named[-1][0], trajectory_source="llm")
            return d

    plan = loop.stroke

    def stroke(motion, scene, obs):  # the named candidate's path leaves the allowed region
        if named and motion.selected == named[-1][0]:
            raise InvalidInput("the stroke path leaves the region the tool may visit")
        return plan(motion, scene, obs)

    loop.task_planner, loop.stroke = Naming(), stroke  # type: ignore[method-assign]
    result = loop.run()
    assert named, "no herd/push with candidates"
    stroke_rec = result.actions[1]
    assert stroke_rec.action in ("herd", "push")  # not turned into a check
    assert stroke_rec.selected == named[0][1] and stroke_rec.selected_by == "rules"
    assert "candidate" in stroke_rec.reason and "refused" in stroke_rec.reason


class OccludingExecutor(FakeExecutor):
    """A cell whose arm stays over the pile after a stroke (a herd that ends down), so the
    frame taken then shows no particle; any other action parks the arm (the view clears)."""

    def __init__(self) -> None:
        super().__init__()
        self.hidden = False

    def observe(self) -> LoopObservation:
        obs = super().observe()
        if self.hidden:
            return LoopObservation(
                time_s=obs.time_s, image=None, H_table_pixel=None, holding=obs.holding,
                on_table=obs.on_table, in_box=0, true_centres=np.zeros((0, 2)),
                particles_total=obs.particles_total,
            )  # fmt: skip
        return obs

    def execute(self, action: object) -> None:
        super().execute(action)
        self.hidden = isinstance(action, Stroke)


def test_a_check_counts_on_the_frame_after_the_arms_parked_not_the_occluded_one():
    ex = OccludingExecutor()
    planning = make_planning(WS, seed=0)

    def see(obs: LoopObservation) -> Perceived:  # what the camera shows
        c = obs.true_centres
        return Perceived(scene_from_particles(c, WS.particle_radius_m) if len(c) else None, c)

    def count(obs: LoopObservation, seen: Perceived) -> int:
        return int(seen.centres.shape[0])

    loop = Loop(ex, WS, planning.task_planner, planning.strategy, see, count,
                LoopSettings(max_actions=6))  # fmt: skip
    result = loop.run()
    kinds = [a.action for a in result.actions]
    assert "check" in kinds  # the occluded frame (0 seen) asks for a check
    assert "release" not in kinds and result.stop_reason != "done"  # 20 are still there
    assert loop.state.checked_on_table in (None, PILE.shape[0])


def test_a_rule_candidate_that_admits_no_stroke_gives_way_to_another_candidate():
    """Seen on test seed 1006 (arms): the rule's candidate path left the region the tool may
    visit, so every herd became a check, 60 times, until the budget ran out. The action tree's
    other candidates (or the turned crossbar) are tried first; a herd/push is executed."""
    from planner.errors import InvalidInput

    ex = FakeExecutor()
    loop = _loop(ex, 3)
    refused: list[int | None] = []
    plan = loop.stroke

    def stroke(motion, scene, obs):  # the rule's candidate's path leaves the allowed region
        c = loop.candidates
        if c is not None and motion.selected == c.rule_choice:
            refused.append(motion.selected)
            raise InvalidInput("the stroke path leaves the region the tool may visit")
        return plan(motion, scene, obs)

    loop.stroke = stroke  # type: ignore[method-assign]
    result = loop.run()
    assert refused, "the rule's candidate was never planned"
    moves = [a for a in result.actions if a.action in ("herd", "push")]
    assert moves and all(a.action != "check" for a in result.actions[:2])
    assert moves[0].selected != refused[0]  # another candidate was executed
    assert any(isinstance(a, Stroke) for a in ex.executed)
