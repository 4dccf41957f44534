"""The values of one run of the loop: its budgets and rules (``LoopSettings``), what it
produced (``LoopResult``) and how many refusals in a row end it."""

from __future__ import annotations

from dataclasses import dataclass, field

from planner.loop.arm_options import ArmOptions
from planner.loop.protocol import LoopObservation
from planner.loop.records import ActionRecord, ObservationRecord

MAX_REFUSALS = 3
"""Consecutive actions the cell may refuse before the loop stops (the world is unchanged by a
refusal, so the same decision would be refused again until the budget ran out)."""


@dataclass(frozen=True)
class LoopSettings:
    """Budgets and rules of one run.

    Attributes:
        max_actions: iterations (decisions) at most.
        max_time_s: the executor's clock budget, seconds.
        clearance_m: crossbar-end clearance from the walls on unrefined paths.
        record_frames: keep each observation's image in its record.
        arm_options: the arms the loop may use and whether the idle arm fences
            (``planner.loop.arm_options``; default both arms, no fence).
    """

    max_actions: int = 80
    max_time_s: float = 900.0
    clearance_m: float = 0.007
    record_frames: bool = False
    arm_options: ArmOptions = field(default_factory=ArmOptions)


@dataclass(frozen=True)
class LoopResult:
    """What a run produced."""

    observations: tuple[ObservationRecord, ...]
    actions: tuple[ActionRecord, ...]
    stop_reason: str
    last: LoopObservation
