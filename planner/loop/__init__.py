"""The one loop (observe -> perceive -> decide -> plan stroke -> execute -> record) and the
executor protocol it drives; importable without pybullet."""

from planner.loop.arms import choose_arm
from planner.loop.loop import Loop, LoopResult, LoopSettings, Perceived, observation_record
from planner.loop.protocol import (
    ExecutionRefused,
    Executor,
    ExecutorStopped,
    LoopAction,
    LoopObservation,
)
from planner.loop.records import ActionRecord, ObservationRecord

__all__ = [
    "ActionRecord",
    "ExecutionRefused",
    "Executor",
    "ExecutorStopped",
    "Loop",
    "LoopAction",
    "LoopObservation",
    "LoopResult",
    "LoopSettings",
    "ObservationRecord",
    "Perceived",
    "choose_arm",
    "observation_record",
]
