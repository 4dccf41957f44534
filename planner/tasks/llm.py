"""The LLM task planner: the paper's description-based planner over a chat-completions model.

Each decision: build the versioned few-shot prompt from the knowledge graph's grounding,
ask the model (or the replay file), validate the JSON answer against the schema and the
preconditions, retry on failure, and fall back to the rules when every attempt fails.
``decide`` never raises for a well-formed graph. Every prompt and decision is logged.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import replace

from planner.tasks.base import Decision, TaskPlanner
from planner.tasks.chat import LLMSettings
from planner.tasks.deadline import StepDeadline
from planner.tasks.exchange import ask_validated
from planner.tasks.knowledge_graph import SceneGraph
from planner.tasks.prompt import PROMPT_VERSION, build_messages
from planner.tasks.recorder import Recorder, request_key
from planner.tasks.rules import RulePlanner, RuleSettings
from planner.tasks.state import TaskPolicy
from planner.tasks.validation import parse_decision

log = logging.getLogger(__name__)


class LLMPlanner:
    """A :class:`~planner.tasks.base.TaskPlanner` asking an OpenAI-compatible model.

    Args:
        settings: endpoint, model, key, timeout and retries.
        rules: thresholds quoted in the prompt and used by the fallback rules.
        policy: precondition policy the answers are validated against.
        recorder: record/replay of responses (off by default).
        fallback: planner used when the model fails; the rules by default.
        sleep: pause function for the retry backoff (injectable for tests).
        deadline: the per-step deadline shared with the VLM (started by the caller, e.g.
            :class:`planner.tasks.session.TaskSession`); None = per-request timeouts only.
    """

    def __init__(
        self,
        settings: LLMSettings,
        *,
        rules: RuleSettings | None = None,
        policy: TaskPolicy | None = None,
        recorder: Recorder | None = None,
        fallback: TaskPlanner | None = None,
        sleep: Callable[[float], None] = time.sleep,
        deadline: StepDeadline | None = None,
    ) -> None:
        self.settings = settings
        self.deadline = deadline
        self.rules = rules or RuleSettings()
        self.policy = policy or TaskPolicy()
        self.recorder = recorder or Recorder()
        self.fallback = fallback or RulePlanner(self.rules)
        self._sleep = sleep

    def decide(self, graph: SceneGraph) -> Decision:
        """The model's next decision for ``graph``, or the fallback's when the model fails."""
        messages = build_messages(graph, self.rules)
        key = request_key(messages)
        log.info(
            "LLM prompt %s (request %s, model %s):\n%s",
            PROMPT_VERSION,
            key[:12],
            self.settings.model,
            messages[-1]["content"],
        )
        log.debug("LLM messages: %s", messages)
        # a replayed answer is the model's recorded answer: the same source, so a replay's
        # action trace is the recorded run's (the report says the recorder replayed)
        source = "llm"
        decision, failure = ask_validated(
            self.settings,
            self.recorder,
            messages,
            lambda content: parse_decision(content, graph, self.policy, source=source),
            kind="task",
            prompt_version=PROMPT_VERSION,
            sleep=self._sleep,
            deadline=self.deadline,
        )
        if decision is not None:
            log.info("LLM decision: %s", decision.to_dict())
            return decision
        fb = self.fallback.decide(graph)
        self.recorder.note_fallback("task", str(failure))
        decision = replace(fb, source="fallback", reason=f"{fb.reason} [LLM failed: {failure}]")
        log.warning("LLM fallback decision: %s", decision.to_dict())
        return decision
