"""The task decision behind ``/v1/plan``: rules or the configured LLM, and the VLM's start.

Only the server's settings name model endpoints (``SHEEPDOG_LLM_URL`` / ``SHEEPDOG_VLM_URL``
or ``sheepdog serve --llm-url/--vlm-url``); a request only chooses ``"planner": "rules"`` or
``"llm"``, and one naming ``llm`` on a server without it answers 422. The knowledge graph
lists the rules' target group's candidate trajectories, so the LLM may name one; with a VLM
and an image request showing few particles, the VLM picks the start among them (the paper's
vision-based planner). Every model call stays within the service's solve deadline and falls
back to the rules' choice.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from service.bodies import ImageUpload
from service.errors import InvalidRequestError
from service.images import decode_image
from service.planner_access import require
from service.settings import ServiceSettings

DecidedBy = Literal["rules", "llm", "fallback"]

MODEL_SHARE = 0.8
"""Share of the solve deadline the model calls of one plan may use together."""


def _model(settings: ServiceSettings, which: str) -> Any:
    chat = require("planner.tasks.chat")
    key = getattr(settings, f"{which}_api_key")
    return chat.LLMSettings(
        base_url=str(getattr(settings, f"{which}_url")),
        model=getattr(settings, f"{which}_model"),
        api_key=key.get_secret_value() if key else "",
        timeout_s=min(settings.llm_timeout_s, settings.solve_deadline_s),
    )


def _deadline(settings: ServiceSettings) -> Any:
    deadline = require("planner.tasks.deadline").StepDeadline(
        MODEL_SHARE * settings.solve_deadline_s
    )
    deadline.start()
    return deadline


def _vlm_start(
    settings: ServiceSettings,
    image: ImageUpload,
    candidates: Any,
    workspace: Any,
    default: int,
    deadline: Any,
) -> int:
    """The VLM's start choice among ``candidates`` for the uploaded image, else ``default``."""
    vlm = require("planner.tasks.vlm")
    rgb = decode_image(image.data, settings.max_image_pixels, image.content_type)
    H = image.options.H_table_pixel
    if H is None:
        H = settings.H_table_pixel
    backend = vlm.VLMBackend(_model(settings, "vlm"), deadline=deadline)
    pick = backend.pick_start(
        rgb,
        candidates.trajectories,
        workspace.gate,
        H_table_pixel=None if H is None else np.array(H, dtype=float),
    )
    return default if pick is None else int(pick)


def decide(
    scene: Any,
    workspace: Any,
    planner: str = "rules",
    settings: ServiceSettings | None = None,
    farthest_points: int = 5,
    image: ImageUpload | None = None,
) -> tuple[Literal["herd", "push"], int, int | None, DecidedBy]:
    """The task planner's herd/push choice, target group, candidate index and who decided.

    The service plans one motion: both tools count as held, so the planner picks between
    ``herd`` and ``push`` (anything else, e.g. a ``check``, falls back to herding the main
    group).

    Raises:
        InvalidRequestError: ``planner="llm"`` on a server without an LLM configured.
    """
    kg = require("planner.tasks.knowledge_graph")
    rules = require("planner.tasks.rules")
    state_mod = require("planner.tasks.state")
    actions = require("planner.tasks.actions")
    cands = require("planner.tasks.candidates")
    tree = require("planner.action_tree")
    vision = require("planner.tasks.vision")
    if planner == "llm" and (settings is None or settings.llm_url is None):
        raise InvalidRequestError(
            'planner "llm" is not configured on this server (SHEEPDOG_LLM_URL)'
        )
    state = state_mod.TaskState(holding=tuple(actions.ARMS))
    graph = kg.observe(scene, workspace, state)
    rule_settings = rules.RuleSettings()
    target = rules.target_group(graph.groups, rule_settings)
    candidates = None
    if target is not None:
        try:
            candidates = cands.candidate_set(
                scene.groups[target.index],
                workspace,
                tree.TreeSettings(k=farthest_points),
                target.index,
            )
        except ValueError:  # planner errors: no tree for this group (plan_motion says why)
            candidates = None
    graph = kg.observe(scene, workspace, state, candidates=candidates)
    deadline = _deadline(settings) if settings is not None else None
    if planner == "llm" and settings is not None:
        llm = require("planner.tasks.llm")
        decision = llm.LLMPlanner(_model(settings, "llm"), deadline=deadline).decide(graph)
    else:
        decision = rules.RulePlanner(rule_settings).decide(graph)
    by: DecidedBy = "llm" if planner == "llm" else "rules"
    if decision.source == "fallback":
        by = "fallback"
    if decision.action not in ("herd", "push"):
        return "herd", 0, None, by
    index = decision.group_index or 0
    if index >= len(scene.groups):
        index = 0
    trajectory = decision.trajectory_index
    if candidates is None or index != candidates.group_index:
        return decision.action, index, None, by
    if trajectory is None:
        trajectory = candidates.rule_choice
    few = graph.particles_on_table <= vision.VisionSettings().vlm_pick_below
    if settings is not None and settings.vlm_url and image is not None and few:
        trajectory = _vlm_start(settings, image, candidates, workspace, trajectory, deadline)
    return decision.action, index, trajectory, by
