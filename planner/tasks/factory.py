"""``make_task_planner``: the one place the CLI and the loop get a task planner from."""

from __future__ import annotations

from dataclasses import dataclass, field

from planner.errors import InvalidInput
from planner.tasks.base import TaskPlanner
from planner.tasks.chat import LLMSettings
from planner.tasks.llm import LLMPlanner
from planner.tasks.recorder import Recorder, RecorderSettings
from planner.tasks.rules import RulePlanner, RuleSettings
from planner.tasks.state import TaskPolicy

KINDS = ("rules", "llm")


@dataclass(frozen=True)
class TaskPlannerSettings:
    """Everything a task planner needs.

    Attributes:
        rules: thresholds of the rules (also quoted in the LLM prompt).
        policy: precondition policy.
        llm: endpoint settings; required for ``kind="llm"``.
        recorder: record/replay of the model's responses.
    """

    rules: RuleSettings = field(default_factory=RuleSettings)
    policy: TaskPolicy = field(default_factory=TaskPolicy)
    llm: LLMSettings | None = None
    recorder: RecorderSettings = field(default_factory=RecorderSettings)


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
