"""``make_task_planner`` / ``make_task_session``: where the CLI and the loop get a task planner.

In replay mode the recording decides what is replayed: its ``session`` header (or, for older
files, the kinds of its exchanges) turns the LLM planner and the VLM on with placeholder
endpoints that are never contacted, and names the recorded models in the report.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from planner.calibration import CameraCalibration
from planner.errors import InvalidInput
from planner.tasks.base import TaskPlanner
from planner.tasks.chat import LLMSettings
from planner.tasks.deadline import StepDeadline
from planner.tasks.llm import LLMPlanner
from planner.tasks.prompt import PROMPT_VERSION
from planner.tasks.recorder import Recorder, RecorderSettings
from planner.tasks.rules import RulePlanner, RuleSettings
from planner.tasks.session import TaskSession
from planner.tasks.state import TaskPolicy
from planner.tasks.vision import VisionCheck, VisionSettings
from planner.tasks.vlm import VLM_PROMPT_VERSION, VLMBackend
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
        step_deadline_s: the budget of every LLM/VLM call of one loop step together
            (seconds; past it the step falls back to the rules / image processing).
    """

    rules: RuleSettings = field(default_factory=RuleSettings)
    policy: TaskPolicy = field(default_factory=TaskPolicy)
    llm: LLMSettings | None = None
    recorder: RecorderSettings = field(default_factory=RecorderSettings)
    vision: VisionSettings = field(default_factory=VisionSettings)
    vlm: LLMSettings | None = None
    step_deadline_s: float | None = 12.0


_OFFLINE_URL = "http://127.0.0.1:9/v1"  # a placeholder endpoint, never contacted in replay


def make_task_planner(
    kind: str,
    settings: TaskPlannerSettings | None = None,
    *,
    recorder: Recorder | None = None,
    deadline: StepDeadline | None = None,
) -> TaskPlanner:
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
            llm = LLMSettings(base_url=_OFFLINE_URL)
        return LLMPlanner(
            llm,
            rules=settings.rules,
            policy=settings.policy,
            recorder=recorder or Recorder(settings.recorder),
            deadline=deadline,
        )
    raise InvalidInput(f"task planner kind must be one of {KINDS}, got {kind!r}")


def make_vision_check(
    settings: TaskPlannerSettings | None = None,
    *,
    H_table_pixel: np.ndarray | None = None,
    workspace: Workspace | None = None,
    recorder: Recorder | None = None,
    deadline: StepDeadline | None = None,
    calibration: CameraCalibration | None = None,
) -> VisionCheck:
    """The ``check()`` implementation: image processing, plus the VLM when configured.

    Pass the task planner's ``recorder`` to keep task and VLM exchanges in one file, and the
    camera's ``calibration`` (lens distortion included) when it is known.
    """
    settings = settings or TaskPlannerSettings()
    vlm = None
    if settings.vlm is not None:
        vlm = VLMBackend(settings.vlm, recorder or Recorder(settings.recorder), deadline=deadline)
    return VisionCheck(settings.vision, vlm=vlm, H_table_pixel=H_table_pixel, workspace=workspace,
                       calibration=calibration)  # fmt: skip


def make_task_session(
    kind: str,
    settings: TaskPlannerSettings | None = None,
    *,
    H_table_pixel: np.ndarray | None = None,
    workspace: Workspace | None = None,
) -> TaskSession:
    """The episode's :class:`TaskSession`: planner and vision check sharing one recorder
    (all exchanges in one JSONL file) and one step deadline.

    In replay mode, a recording with task exchanges replays the LLM planner and one with VLM
    exchanges the VLM, whatever ``kind`` and ``settings.vlm`` say.

    Raises:
        InvalidInput: unknown kind, ``"llm"`` without LLM settings, an unreadable replay file.
    """
    settings = settings or TaskPlannerSettings()
    recorder = Recorder(settings.recorder)
    deadline = StepDeadline(settings.step_deadline_s)
    model = settings.llm.model if settings.llm is not None else None
    vlm_model = settings.vlm.model if settings.vlm is not None else None
    if recorder.mode == "replay":
        header = recorder.header
        if "task" in recorder.recorded_kinds:
            kind = "llm"
            model = header.get("model") or model or "recorded"
        if recorder.recorded_kinds & {"vlm-count", "vlm-pick"}:
            vlm_model = header.get("vlm_model") or vlm_model or "recorded"
            if settings.vlm is None:
                settings = replace(settings, vlm=LLMSettings(base_url=_OFFLINE_URL))
    if kind != "llm":
        model = None
    planner = make_task_planner(kind, settings, recorder=recorder, deadline=deadline)
    vision = make_vision_check(
        settings,
        H_table_pixel=H_table_pixel,
        workspace=workspace,
        recorder=recorder,
        deadline=deadline,
    )
    recorder.write_header(
        {
            "planner": kind,
            "model": model,
            "prompt_version": PROMPT_VERSION if kind == "llm" else None,
            "vlm_model": vlm_model,
            "vlm_prompt_version": VLM_PROMPT_VERSION if vlm_model else None,
            "step_deadline_s": settings.step_deadline_s,
        }
    )
    return TaskSession(kind, planner, vision, recorder, deadline, model=model, vlm_model=vlm_model)
