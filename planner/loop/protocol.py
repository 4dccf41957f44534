"""The executor protocol the one loop drives, and what an executor observes.

Three implementations: the twin's kinematic tools and the twin's arms
(``twin.executor.TwinExecutor``), and the UR3s over RTDE (``clients.robot_executor``), whose
dry run is the twin executing exactly the commands RTDE would get.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from planner.calibration import CameraCalibration
from planner.errors import PlannerError
from planner.stroke.value import Stroke, StrokeSettings, ToolState
from planner.tasks.actions import Check, Grasp, Release

LoopAction = Grasp | Release | Check | Stroke


class ExecutionRefused(PlannerError):
    """The executor refused an action before anything moved (e.g. a stroke no UR3 can
    follow); the world is unchanged and the loop observes again."""


class ExecutorStopped(PlannerError):
    """The executor stopped the cell (a fault: no camera frame, an arm fault, an overrun);
    nothing more can be executed. The loop ends, keeping what it recorded, with the stop
    reason ``"stopped: <message>"``."""


@dataclass(frozen=True, eq=False)
class LoopObservation:
    """What the loop sees after an action (table frame, metres, seconds).

    Attributes:
        time_s: the executor's clock (twin: simulated time since reset).
        image: (h, w, 3) uint8 RGB top-down image, or None.
        H_table_pixel: (3, 3) homography from image pixels to the table frame, or None.
        tool_poses: {arm: (4,) tooltip ``(x, y, z, yaw)``}.
        holding: {arm: whether it holds its tool}.
        on_table, in_box: true particle counts when the executor knows them (the twin).
        true_centres: (n, 2) true centres of the particles on the table, when known.
        particles_total: particles in the scenario, when known.
        calibration: the camera's intrinsics and lens distortion with ``H_table_pixel``
            (``planner.calibration.CameraCalibration``), when the executor knows them; None
            means an ideal lens described by ``H_table_pixel`` alone.
    """

    time_s: float
    image: np.ndarray | None
    H_table_pixel: np.ndarray | None
    tool_poses: dict[str, np.ndarray] = field(default_factory=dict)
    holding: dict[str, bool] = field(default_factory=dict)
    on_table: int | None = None
    in_box: int | None = None
    true_centres: np.ndarray | None = None
    particles_total: int | None = None
    calibration: CameraCalibration | None = None

    def tool(self, arm: str) -> ToolState:
        """The measured state of ``arm``'s tool."""
        pose = self.tool_poses.get(arm)
        return ToolState(
            None if pose is None else np.asarray(pose, dtype=float),
            bool(self.holding.get(arm, False)),
        )


class Executor(Protocol):
    """Runs the loop's actions on a cell. Strokes are executed as they are."""

    settings: StrokeSettings

    def observe(self) -> LoopObservation:
        """The cell now (renders/reads the camera).

        Raises:
            ExecutorStopped: no observation can be had (the cell is stopped).
        """
        ...

    def refusal(self, stroke: Stroke) -> str | None:
        """Why ``execute(stroke)`` would be refused (reach, joint limits, safety envelope),
        or None; moves nothing and ignores whether the arm holds its tool."""
        ...

    def execute(self, action: LoopAction) -> None:
        """Execute one action.

        Raises:
            ExecutionRefused: refused before anything moved.
            ExecutorStopped: a fault stopped the cell.
        """
        ...
