"""The executable timed stroke and the settings it is planned with (table frame, SI units).

A tool pose is ``(x, y, z, yaw)``: the tooltip (centre of the crossbar's bottom face) in the
table frame, metres, and the heading in radians; the crossbar lies perpendicular to the
heading. A :class:`Stroke` is a polyline of such poses with a time for each; between two
poses the tool moves linearly in position and heading. Executors sample it at their own rate
(:meth:`Stroke.at`, :meth:`Stroke.sample`) and change nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from planner.errors import InvalidInput

StrokeKind = Literal["herd", "push"]
Part = Literal["approach", "lower", "stroke", "lift"]
PARTS: tuple[str, ...] = ("approach", "lower", "stroke", "lift")
POSE_DECIMALS = 7
"""Stroke poses are kept on a 0.1 um / 0.1 urad grid, so a stroke sent as base-frame TCP
poses and mapped back (the robot's dry run) lands on the same values (unless a value sits
within floating-point noise of a grid boundary)."""


@dataclass(frozen=True)
class StrokeSettings:
    """Heights, clearances and speeds of a stroke (metres, m/s).

    Attributes:
        work_z_m: tooltip height while on the table.
        hover_z_m: height the tool is lowered from and lifted to.
        back_off_m: the tool touches down this far behind the path's first point.
        gate_entry_m: how far beyond the gate plane (through the opening) the tool may go.
        turn_arm_m: the crossbar's half length: while the heading turns, the stroke slows so
            the crossbar's ends move no faster than the tool speed.
        tool_speed_mps: tooltip speed along a stroke planned without MPC timing.
        lower_speed_mps: vertical speed when lowering or lifting the tool.
        max_speed_mps: the fastest the tool may slide (an MPC time profile is slowed to it).
        run_on_m: a herding stroke whose start lies within this distance of the tool, which
            is down on the table, runs on from the tool's pose without a lift.
        mpc_timing: time the slide by the MPC's speeds when the path is its trajectory.
        check_step_m, max_points, max_length_m: validation of planned paths.
    """

    work_z_m: float = 0.002
    hover_z_m: float = 0.06
    back_off_m: float = 0.015
    gate_entry_m: float = 0.03
    turn_arm_m: float = 0.05
    tool_speed_mps: float = 0.05
    lower_speed_mps: float = 0.10
    max_speed_mps: float = 0.10
    run_on_m: float = 0.05
    mpc_timing: bool = True
    check_step_m: float = 0.005
    max_points: int = 10_000
    max_length_m: float = 10.0

    def __post_init__(self) -> None:
        for name in ("hover_z_m", "tool_speed_mps", "lower_speed_mps", "max_speed_mps"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InvalidInput(f"{name} must be a positive finite number, got {v!r}")
        if not (math.isfinite(self.run_on_m) and self.run_on_m >= 0):
            raise InvalidInput(f"run_on_m must be a finite length >= 0, got {self.run_on_m!r}")


@dataclass(frozen=True)
class ToolState:
    """The measured state of one arm's tool.

    Attributes:
        pose: (4,) tooltip ``(x, y, z, yaw)``, table frame, or None when unknown.
        holding: whether the arm holds its tool.
    """

    pose: np.ndarray | None
    holding: bool = True

    def down(self, settings: StrokeSettings) -> bool:
        """Whether the tool rests at working height on the table (within 5 mm)."""
        return self.pose is not None and abs(float(self.pose[2]) - settings.work_z_m) < 0.005


@dataclass(frozen=True, eq=False)
class Stroke:
    """One executable herd/push stroke.

    Attributes:
        arm: the arm that executes it.
        kind: ``"herd"`` or ``"push"``.
        poses: (k, 4) tool poses ``(x, y, z, yaw)``, table frame; yaw unwrapped (continuous);
            rounded to ``POSE_DECIMALS``.
        times: (k,) seconds from the stroke's start, ``times[0] == 0``, non-decreasing.
        parts: (k,) the part each pose belongs to, one of ``PARTS``.
        path: (m, 2) the planned tooltip path on the table (after every rule).
        headings: (m,) the heading at each path point, radians.
        mpc_status: the refiner's status, or None when the path was not refined.
        mpc_solve_s: the refiner's solve time, seconds, or None.
        lifted: whether the stroke starts in the air (approach and lower) rather than running
            on from the tool's pose on the table.
        ends_down: whether the tool stays on the table at the end (no lift part).
        timed_by_mpc: whether the slide follows the MPC's time profile.
        candidates: the candidate trajectories it was chosen from, each (m, 2).
        selected: index of the chosen candidate, or None.
    """

    arm: str
    kind: str
    poses: np.ndarray
    times: np.ndarray
    parts: tuple[str, ...]
    path: np.ndarray
    headings: np.ndarray
    mpc_status: str | None = None
    mpc_solve_s: float | None = None
    lifted: bool = True
    ends_down: bool = False
    timed_by_mpc: bool = False
    candidates: tuple[np.ndarray, ...] = field(default=())
    selected: int | None = None

    def __post_init__(self) -> None:
        poses = np.round(np.array(self.poses, dtype=float), POSE_DECIMALS)
        times = np.array(self.times, dtype=float).reshape(-1)
        if poses.ndim != 2 or poses.shape[1] != 4 or poses.shape[0] < 2:
            raise InvalidInput(f"stroke poses must be (k >= 2, 4), got {poses.shape}")
        if times.shape[0] != poses.shape[0] or len(self.parts) != poses.shape[0]:
            raise InvalidInput("a stroke needs one time and one part per pose")
        if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(times))):
            raise InvalidInput("stroke poses and times must be finite")
        if times[0] != 0 or np.any(np.diff(times) < 0):
            raise InvalidInput("stroke times must start at 0 and never decrease")
        if set(self.parts) - set(PARTS):
            raise InvalidInput(f"stroke parts must be among {PARTS}")
        if self.kind not in ("herd", "push"):
            raise InvalidInput(f"stroke kind must be herd or push, got {self.kind!r}")
        for name, arr in (("poses", poses), ("times", times)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        for name in ("path", "headings"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def name(self) -> str:
        """The action kind (so a stroke updates the task state like a ``Herd``/``Push``)."""
        return self.kind

    @property
    def duration_s(self) -> float:
        """Time from the first to the last pose, seconds."""
        return float(self.times[-1])

    def part(self, name: str) -> np.ndarray:
        """The poses (j, 4) labelled ``name``."""
        return self.poses[np.array([p == name for p in self.parts], dtype=bool)]

    def at(self, t: object) -> np.ndarray:
        """Poses (n, 4) at times ``t`` (n,) seconds, linear between keyframes, clamped."""
        tt = np.clip(np.asarray(t, dtype=float).reshape(-1), 0.0, self.duration_s)
        return np.column_stack([np.interp(tt, self.times, self.poses[:, j]) for j in range(4)])

    def sample(self, dt_s: float) -> np.ndarray:
        """Poses (n, 4) at ``dt_s, 2 dt_s, ...`` up to and including the end: one per executor
        tick after the first pose (the executor is at ``poses[0]`` when it starts)."""
        n = max(1, int(math.ceil(self.duration_s / dt_s - 1e-9)))
        return self.at(np.minimum(np.arange(1, n + 1) * dt_s, self.duration_s))

    def with_arm(self, arm: str) -> Stroke:
        """The same stroke for another arm."""
        from dataclasses import replace

        return replace(self, arm=arm)

    def slowed(self, factor: float) -> Stroke:
        """The same poses with every time stretched by ``factor`` (>= 1): an arm following
        it passes through the same joints, each joint ``factor`` times slower (the retiming
        of a stroke that would turn a joint faster than its limit near a singularity).

        Raises:
            InvalidInput: ``factor`` is not a finite number >= 1.
        """
        from dataclasses import replace

        if isinstance(factor, bool) or not (np.isfinite(factor) and factor >= 1):
            raise InvalidInput(f"a stroke is slowed by a finite factor >= 1, got {factor!r}")
        return replace(self, times=self.times * float(factor), timed_by_mpc=False)
