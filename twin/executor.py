"""The twin as the loop's executor (kinematic tools or the UR3s, by the cell's mode).

``TwinExecutor`` runs ``planner.loop``'s actions on a ``HerdingCell``: strokes as they are
(sampled every physics step), grasp/check/release as the cell's actions; a ``TwinError``
before anything moved becomes ``ExecutionRefused``. A ``planner.fence.FencedStroke`` is three
cell operations: the fence arm's lowering (a stroke that ends down without sliding, which the
cell holds down while the other arm strokes), the herding stroke, and ``cell.park`` of the
fence arm (the robot executor sends the same three).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import replace

import numpy as np

from planner.feasibility import MIN_CLEARANCE_M
from planner.fence import Fence, FencedStroke, links_clear
from planner.loop.protocol import ExecutionRefused, LoopAction, LoopObservation
from planner.reach import ArmModel
from planner.stroke.value import Stroke, StrokeSettings
from twin.cell import HerdingCell, Observation
from twin.errors import TwinError


def loop_observation(cell: HerdingCell, obs: Observation, total: int | None) -> LoopObservation:
    """A cell observation as the loop sees it (true counts and centres included)."""
    return LoopObservation(
        time_s=float(obs.sim_time_s),
        image=obs.image,
        H_table_pixel=np.asarray(cell.camera.H_table_pixel),
        tool_poses={a: np.asarray(p, dtype=float) for a, p in obs.tool_poses.items()},
        holding=dict(obs.holding),
        on_table=int(np.sum(obs.on_table)),
        in_box=int(np.sum(obs.in_box)),
        true_centres=np.asarray(obs.particles[obs.on_table, :2]),
        particles_total=total,
        calibration=cell.calibration,
    )


class TwinExecutor:
    """Executes the loop's actions on a reset ``HerdingCell``.

    Args:
        cell: the cell (its mode decides kinematic tools or arms).
        total: the scenario's particle count (for the records).
        settings: the stroke settings the loop plans with (default: the cell's motion
            settings at its physics tool and lowering speeds).
        render: put a camera image in every observation (False when nothing reads it, e.g.
            planning on the true state without a video: rendering is most of an episode's
            non-physics time).
    """

    def __init__(
        self,
        cell: HerdingCell,
        total: int | None = None,
        settings: StrokeSettings | None = None,
        render: bool = True,
    ) -> None:
        self.cell = cell
        self.total = total
        self.render = render
        ph = cell.config.physics
        self.settings = settings or replace(
            cell.config.motion, tool_speed_mps=ph.tool_speed_mps, lower_speed_mps=ph.lower_speed_mps
        )

    def observe(self) -> LoopObservation:
        return loop_observation(self.cell, self.cell.observe(render=self.render), self.total)

    def refusal(self, stroke: Stroke) -> str | None:
        if self.cell.config.mode != "arms":
            return None
        fence = stroke.fence if isinstance(stroke, FencedStroke) else None
        why = self.cell.stroke_refusal(stroke)
        if why is not None or fence is None:
            return why
        return self._fence_refusal(stroke, fence)

    def _fence_refusal(self, stroke: Stroke, fence: Fence) -> str | None:
        """Why the fence cannot stand while ``stroke`` runs: the fence arm cannot lower its
        tool there (reach, joints, links against the cell and the herding arm where it is
        now), or the herding arm's links along its stroke come within ``MIN_CLEARANCE_M`` of
        the fence arm's links at the fence (``planner.fence.links_clear``)."""
        cell = self.cell
        why = cell.stroke_refusal(fence.stroke)
        if why is not None:
            return f"the fence: {why}"
        try:
            herd = cell.stroke_checks(stroke, arms=(stroke.arm,))[stroke.arm]
            down = cell.stroke_checks(fence.stroke, arms=(fence.arm,))[fence.arm]
        except TwinError as exc:
            return f"the fence: {exc}"
        if herd.q is None or down.q is None:
            return "the fence: no joint plan"
        layout = cell.config.cell_layout
        ok, gap = links_clear(
            ArmModel(layout.mount(stroke.arm), layout), herd.q,
            ArmModel(layout.mount(fence.arm), layout), down.q[-1], MIN_CLEARANCE_M + LINK_MARGIN_M,
        )  # fmt: skip
        if not ok:
            return f"the {stroke.arm} arm's links pass {gap:.3f} m from the fencing {fence.arm} arm"
        with _joints_at(cell, fence.arm, down.q[-1]):  # the stroke's own check, fence down
            why = cell.stroke_refusal(stroke)
        return None if why is None else f"with the fence down: {why}"

    def score(self, stroke: Stroke) -> float:
        """How well the stroke's arm executes it, 0..1 (``planner.feasibility``; 0: it cannot;
        1 in ``kinematic`` mode)."""
        if self.cell.config.mode != "arms":
            return 1.0
        try:
            return self.cell.stroke_checks(stroke, arms=(stroke.arm,))[stroke.arm].score
        except TwinError:
            return 0.0

    def speed_fraction(self, stroke: Stroke) -> float:
        """The stroke's arm's peak joint speed over its UR3 limit along the stroke (> 1: too
        fast; inf when some pose has no joint solution; 0 in ``kinematic`` mode): the factor
        by which the loop slows a stroke that is refused only for its speed."""
        if self.cell.config.mode != "arms":
            return 0.0
        try:
            return float(self.cell.stroke_checks(stroke, arms=(stroke.arm,))[stroke.arm]
                         .peak_speed_fraction)  # fmt: skip
        except TwinError:
            return float("inf")

    def execute(self, action: LoopAction) -> None:
        fence = action.fence if isinstance(action, FencedStroke) else None
        try:
            if fence is None:
                self.cell.step(action)
                return
            self.cell.step(fence.stroke)
        except TwinError as exc:
            raise ExecutionRefused(str(exc)) from exc
        try:
            self.cell.step(action)
        except TwinError:  # refusal() checked it with the fence down; a small joint difference
            self.cell.park(fence.arm)  # the stroke goes without its fence
            try:
                self.cell.step(action)
            except TwinError as exc:
                raise ExecutionRefused(str(exc)) from exc
            return
        self.cell.park(fence.arm)


LINK_MARGIN_M = 0.01
"""Margin over ``MIN_CLEARANCE_M`` the herding arm's links keep from the fencing arm's in the
check before the fence goes down (the executed joints differ a little from the checked)."""


@contextlib.contextmanager
def _joints_at(cell: HerdingCell, arm: str, q: np.ndarray) -> Iterator[None]:
    """The rig's record of ``arm``'s joints set to ``q`` (nothing moves in the simulation),
    so a check of the other arm's stroke sees ``arm``'s links there."""
    rig = cell._rig  # the twin's own rig (arms mode)
    saved = rig.q[arm]
    rig.q[arm] = np.asarray(q, dtype=float)
    try:
        yield
    finally:
        rig.q[arm] = saved
