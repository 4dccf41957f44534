"""``make_task_planner``: the one place the CLI and the loop get a task planner from."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.errors import InvalidInput
from planner.tasks.base import TaskPlanner
from planner.tasks.chat import LLMSettings
from planner.tasks.llm import LLMPlanner
from planner.tasks.recorder import Recorder, RecorderSettings
from planner.tasks.rules import RulePlanner, RuleSettings
from planner.tasks.state import TaskPolicy
from planner.tasks.vision import VisionCheck, VisionSettings
from planner.tasks.vlm import VLMBackend
from planner.workspace import Workspace

KINDS = ("rules", "llm")


@dataclass(frozen=True)
class TaskPlannerSettings:
    """Everything a task planner needs.

    Attributes:
        rules: thresholds of the rules (also quoted in the LLM prompt).
        policy: precondition policy.
        llm: endpoint settings; required for ``kind="llm"``.
        recorder: record/replay of the model's responses (task and VLM exchanges).
        vision: thresholds of the vision check.
        vlm: endpoint settings of the optional VLM backend (None: image processing only).
    """

    rules: RuleSettings = field(default_factory=RuleSettings)
    policy: TaskPolicy = field(default_factory=TaskPolicy)
    llm: LLMSettings | None = None
    recorder: RecorderSettings = field(default_factory=RecorderSettings)
    vision: VisionSettings = field(default_factory=VisionSettings)
    vlm: LLMSettings | None = None


def make_task_planner(kind: str, settings: TaskPlannerSettings | None = None) -> TaskPlanner:
    """A task planner by name: ``"rules"`` (offline default) or ``"llm"``.

    Raises:
        InvalidInput: unknown kind, or ``"llm"`` without LLM settings (outside replay).
    """
    settings = settings or TaskPlannerSettings()
    if kind == "rules":
        return RulePlanner(settings.rules)
    if kind == "llm":
        llm = settings.llm
        if llm is None:
            if settings.recorder.mode != "replay":
                raise InvalidInput("the llm planner needs LLM settings (base_url, model, ...)")
            llm = LLMSettings(base_url="http://127.0.0.1:9/v1")  # never contacted in replay
        return LLMPlanner(
            llm, rules=settings.rules, policy=settings.policy, recorder=Recorder(settings.recorder)
        )
    raise InvalidInput(f"task planner kind must be one of {KINDS}, got {kind!r}")


def make_vision_check(
    settings: TaskPlannerSettings | None = None,
    *,
    H_table_pixel: np.ndarray | None = None,
    workspace: Workspace | None = None,
    recorder: Recorder | None = None,
    region: np.ndarray | None = None,
) -> VisionCheck:
    """The ``check()`` implementation: image processing, plus the VLM when configured.

    Pass the task planner's ``recorder`` to keep task and VLM exchanges in one file.
    """
    settings = settings or TaskPlannerSettings()
    vlm = None
    if settings.vlm is not None:
        vlm = VLMBackend(settings.vlm, recorder or Recorder(settings.recorder))
    return VisionCheck(
        settings.vision, vlm=vlm, H_table_pixel=H_table_pixel, workspace=workspace, region=region
    )
