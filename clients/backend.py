"""The ``RobotBackend`` Protocol: what the executor needs from a pair of arms.

Implemented by :class:`clients.ur_rtde_backend.UrRtdeBackend` (real UR3 arms over RTDE) and
:class:`clients.twin_backend.TwinBackend` (the PyBullet twin: the dry run). Poses are UR pose
vectors ``[x, y, z, rx, ry, rz]`` in the named arm's base frame (metres, rotation vector).
A backend is a context manager whose exit always stops every arm.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

#: UR safety modes (``getSafetyMode``) that allow motion: 1 NORMAL, 2 REDUCED. Others include
#: 3 PROTECTIVE_STOP, 5 SAFEGUARD_STOP, 6/7 SYSTEM/ROBOT_EMERGENCY_STOP, 8 VIOLATION, 9 FAULT.
SAFETY_MODES_OK = (1, 2)


@dataclass(frozen=True)
class ArmStatus:
    """A snapshot of one arm's safety state."""

    arm: str
    connected: bool
    safety_mode: int
    protective_stop: bool
    emergency_stop: bool
    program_running: bool = True  # the RTDE control script runs on the controller

    @property
    def ok(self) -> bool:
        """True when the arm may move: connected, no stop, safety mode normal or reduced."""
        return (
            self.connected
            and not self.protective_stop
            and not self.emergency_stop
            and self.safety_mode in SAFETY_MODES_OK
            and self.program_running
        )

    @property
    def stops_clear(self) -> bool:
        """True when the arm reports no protective stop or e-stop and a normal or reduced
        safety mode (whether or not its link and script still run)."""
        return (
            not self.protective_stop
            and not self.emergency_stop
            and self.safety_mode in SAFETY_MODES_OK
        )

    def describe(self) -> str:
        """A short human-readable reason when not ok."""
        if not self.connected:
            return f"{self.arm} arm disconnected"
        if self.emergency_stop:
            return f"{self.arm} arm emergency-stopped"
        if self.protective_stop:
            return f"{self.arm} arm protective-stopped"
        if self.safety_mode not in SAFETY_MODES_OK:
            return f"{self.arm} arm in safety mode {self.safety_mode}"
        if not self.program_running:
            return f"{self.arm} arm: the RTDE control script is not running (stopped?)"
        return f"{self.arm} arm ok"


@runtime_checkable
class RobotBackend(Protocol):
    """Two (or one) arms that execute approved TCP paths and rack moves."""

    live: bool  # True when commands move real hardware
    heartbeat: Callable[[], None] | None  # set by the executor; called while a motion runs

    def connect(self) -> None:
        """Connect every arm within our deadline; raise DeadlineExceeded or RobotFault."""

    def close(self) -> None:
        """Stop every arm and disconnect. Never raises."""

    def __enter__(self) -> RobotBackend: ...

    def __exit__(self, *exc: object) -> None: ...

    def status(self, arm: str) -> ArmStatus:
        """The arm's current safety state."""

    def execute_stroke(self, arm: str, poses_base: np.ndarray, times_s: np.ndarray) -> None:
        """Follow a planned stroke: (k, 6) TCP poses with times (k,) seconds from its start,
        approach, lower and lift included, linear between poses.

        The backend re-checks every pose with the safety guard before sending it, and stops
        the arm (and the other arm) on any fault, raising RobotFault, DeadlineExceeded or
        SafetyViolation.
        """

    def move_rack(self, arm: str, grasp: bool) -> None:
        """Take the tool from (``grasp``) or return it to the arm's rack."""

    def park(self, arm: str, pose_base: np.ndarray) -> None:
        """Lift the held tool off the table from ``pose_base`` (6,) (where a stroke that ended
        down left it) and move it to its park pose, out of the camera's view."""

    def stop_all(self, reason: str) -> None:
        """Stop every arm now (best effort, never raises)."""

    def keepalive(self) -> None:
        """Kick controller-side watchdogs (called while the executor loop is alive)."""
