# mypy: disable-error-code="attr-defined"
# (a mixin: the state its methods read is set in HerdingCell (twin.cell)'s __init__)
"""Stroke execution of ``twin.cell.HerdingCell``: timing a herd/push, checking it against
the arms, running it (``CellStrokes``, a mixin moved from ``twin.cell``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from planner.feasibility import StrokeCheck
from planner.fence import is_fence
from planner.stroke.value import Stroke
from planner.tasks.actions import ARMS, Herd, Push
from twin.arms import TRANSIT_Z_M, arms_reaching
from twin.errors import TwinError, UnknownAction
from twin.motion import action_stroke, densify, part_ends, stroke_poses, validate_path


class CellStrokes:
    """The herd/push methods of ``HerdingCell`` (see ``twin.cell``)."""

    def reachable_arms(self, path: object, headings: object = None) -> tuple[str, ...]:
        """The arms whose UR3 can follow ``path`` (m, 2) with the tool down, at working and
        transit heights (the check ``arms`` mode applies; ``kinematic`` mode does not
        restrict arms). Raises ``InvalidPath``/``PathOutsideTable`` like ``step``."""
        cfg = self.config
        pts, _ = validate_path(path, headings, cfg.workspace, cfg.motion)
        return arms_reaching(
            densify(pts, 0.01), (cfg.motion.work_z_m, TRANSIT_Z_M), cfg.cell_layout
        )

    def stroke_refusal(self, action: Herd | Push | Stroke) -> str | None:
        """Why ``step`` would refuse the herd/push ``action``, or None when it would run.

        Checks the arm and the path and, in ``arms`` mode, plans the arm's whole stroke
        (reach, joint limits and speeds) without moving anything; whether the arm holds its
        tool is not checked, so a motion can be planned for the arm that is to take its tool
        next.

        Raises:
            UnknownAction: ``action`` is not a ``Herd`` or ``Push``.
            NotReset: before ``reset`` or after ``close``.
        """
        self._check_ready()
        assert self._rig is not None
        if not isinstance(action, Herd | Push | Stroke):
            raise UnknownAction(
                f"stroke_refusal takes a Herd or Push (or a Stroke), got {type(action).__name__}"
            )
        try:
            arm, poses = self._stroke_poses(action)
            self._rig.check_reachable(arm, poses)
        except TwinError as exc:
            return str(exc)
        return None

    def stroke_checks(
        self, action: Herd | Push | Stroke, arms: tuple[str, ...] = ARMS
    ) -> dict[str, StrokeCheck]:
        """The ``planner.feasibility`` verdict of each of ``arms`` on the stroke of ``action``
        (its ``arm`` field is ignored). In ``kinematic`` mode every arm can (score 1).

        Raises:
            UnknownAction: ``action`` is not a ``Herd`` or ``Push``.
            InvalidPath, PathOutsideTable: like ``step``.
            NotReset: before ``reset`` or after ``close``.
        """
        self._check_ready()
        if not isinstance(action, Herd | Push | Stroke):
            raise UnknownAction(f"stroke_checks takes a Herd or Push, got {type(action).__name__}")
        _, poses = self._stroke_poses(replace(action, arm=ARMS[0]))
        if self.config.mode != "arms":
            return {arm: StrokeCheck(arm, True, None, None, 0.0, score=1.0) for arm in arms}
        return {self._arm(arm): self._rig.stroke_check(arm, poses) for arm in arms}

    def _stroke_poses(self, action: Herd | Push | Stroke) -> tuple[str, np.ndarray]:
        """(arm, per-step tool poses) of a herd/push stroke; raises like ``step``."""
        arm, stroke = self._timed(action)
        return arm, stroke_poses(stroke, self.config.physics.time_step_s)

    def _timed(self, action: Herd | Push | Stroke) -> tuple[str, Stroke]:
        """(arm, the stroke to execute). A planner ``Stroke`` is executed as it is (its poses
        are checked against the allowed region first); a ``Herd``/``Push`` value is timed here
        at the physics settings' tool speed (``twin.motion.action_stroke``)."""
        cfg = self.config
        arm = self._arm(action.arm)
        ph = cfg.physics
        if isinstance(action, Stroke):
            validate_path(action.poses[:, :2], action.poses[:, 3], cfg.workspace, cfg.motion)
            return arm, action
        path, headings = validate_path(action.path, action.headings, cfg.workspace, cfg.motion)
        settings = replace(
            cfg.motion, tool_speed_mps=ph.tool_speed_mps, lower_speed_mps=ph.lower_speed_mps
        )
        return arm, action_stroke(path, headings, settings)

    def _stroke(self, action: Herd | Push | Stroke) -> float:
        rig = self._rig
        assert rig is not None
        arm, stroke = self._timed(action)
        dt = self.config.physics.time_step_s
        poses = stroke_poses(stroke, dt)
        rig.require_tool(arm)
        self._lift_all(keep=None if stroke.lifted else arm)
        rig.check_reachable(arm, poses)
        lag = rig.follow(arm, poses, hold_at=part_ends(stroke, dt))
        self._fences.discard(arm)
        if is_fence(stroke):  # held down while the other arm strokes, until park(arm)
            self._fences.add(arm)
        if not stroke.ends_down:
            rig.park(arm)
        self._settle()
        return lag

    def park(self, arm: str) -> None:
        """Lift ``arm``'s held tool if it is down on the table (e.g. a fence,
        ``planner.fence``) and park it out of the camera's view; the particles settle."""
        self._check_ready()
        assert self._rig is not None
        self._fences.discard(self._arm(arm))
        if self._rig.holding[arm] and self._rig.pose(arm)[2] < self.config.motion.hover_z_m - 0.01:
            self._rig.park(arm)
            self._settle()

    def _lift_all(self, keep: str | None = None) -> None:
        """Lift and park every held tool (but ``keep``'s and a fence's) left down on the table
        by a herding stroke that ended down (``Stroke.ends_down``)."""
        rig = self._rig
        assert rig is not None
        for arm in ARMS:
            if (
                arm != keep
                and arm not in self._fences
                and rig.holding[arm]
                and rig.pose(arm)[2] < self.config.motion.hover_z_m - 0.01
            ):
                rig.park(arm)
