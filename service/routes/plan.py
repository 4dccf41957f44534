"""``POST /v1/plan``: scene -> action (herd/push), candidate trajectories, MPC refinement.

Two worker jobs under the outer deadline: (1) the scene and the task decision (``planner.tasks``;
``"planner": "rules"`` by default: herd while the target group is far or loose, push when it
is near the gate and compact; ``"llm"``: the LLM the server's settings name, over the
knowledge graph with the candidates, falling back to the rules); (2)
``planner.pipeline.plan_motion`` (action tree + MPC) following the decision's candidate. When
(2) runs past the deadline the answer still carries the action and cohesion, with no
candidates and ``refined.status == "timeout"``. A request naming ``llm`` on a server without
one configured answers 422.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from fastapi import APIRouter, Depends, Request

from service.bodies import ImageUpload, read_json_or_image
from service.deps import get_pool, get_settings
from service.errors import DeadlineExceededError, InvalidRequestError
from service.planner_access import require
from service.routes.analyze import scene_from_request
from service.routes.refine import thread_refiner
from service.schemas import (
    CellGeometry,
    PlanImageOptions,
    PlanRequest,
    PlanResponse,
    cohesion_out,
    refined_out,
    timeout_refined,
    workspace_from_request,
)
from service.settings import ServiceSettings
from service.workers import JobTimeout, WorkerPool

router = APIRouter(tags=["plan"])
DecidedBy = Literal["rules", "llm", "fallback"]


def _llm_planner(settings: ServiceSettings) -> Any:
    """The LLM task planner of the server's settings (its calls within the solve deadline)."""
    chat = require("planner.tasks.chat")
    llm = require("planner.tasks.llm")
    deadline_mod = require("planner.tasks.deadline")
    key = settings.llm_api_key.get_secret_value() if settings.llm_api_key else ""
    llm_settings = chat.LLMSettings(
        base_url=str(settings.llm_url),
        model=settings.llm_model,
        api_key=key,
        timeout_s=min(settings.llm_timeout_s, settings.solve_deadline_s),
    )
    deadline = deadline_mod.StepDeadline(0.8 * settings.solve_deadline_s)
    deadline.start()
    return llm.LLMPlanner(llm_settings, deadline=deadline)


def decide(
    scene: Any,
    workspace: Any,
    planner: str = "rules",
    settings: ServiceSettings | None = None,
    farthest_points: int = 5,
) -> tuple[Literal["herd", "push"], int, int | None, DecidedBy]:
    """The task planner's herd/push choice, target group, candidate index and who decided.

    The service plans one motion: both tools count as held, so the planner picks between
    ``herd`` and ``push`` (anything else, e.g. a ``check``, falls back to herding the main
    group). The graph lists the rules' target group's candidate trajectories, so an LLM may
    name one.
    """
    kg = require("planner.tasks.knowledge_graph")
    rules = require("planner.tasks.rules")
    state_mod = require("planner.tasks.state")
    actions = require("planner.tasks.actions")
    cands = require("planner.tasks.candidates")
    tree = require("planner.action_tree")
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
    if planner == "llm":
        if settings is None or settings.llm_url is None:
            raise InvalidRequestError(
                'planner "llm" is not configured on this server (SHEEPDOG_LLM_URL)'
            )
        decision = _llm_planner(settings).decide(graph)
    else:
        decision = rules.RulePlanner(rule_settings).decide(graph)
    by: DecidedBy = "llm" if planner == "llm" else "rules"
    if decision.source == "fallback":
        by = "fallback"
    index = decision.group_index or 0
    if index >= len(scene.groups):
        index = 0
    trajectory = decision.trajectory_index
    if candidates is None or index != candidates.group_index:
        trajectory = None
    if decision.action in ("herd", "push"):
        return decision.action, index, trajectory, by
    return "herd", 0, None, by


def _scene_job(
    body: PlanRequest | ImageUpload, settings: ServiceSettings
) -> tuple[Any, Any, Literal["herd", "push"], Any, int | None, DecidedBy]:
    scene = scene_from_request(body, settings)
    if scene.frame != "table":
        raise InvalidRequestError(
            "planning needs the table frame: give the homography H_table_pixel with the image "
            "or configure "
            "SHEEPDOG_H_TABLE_PIXEL"
        )
    geom: CellGeometry = body.options if isinstance(body, ImageUpload) else body
    workspace = workspace_from_request(geom, float(scene.particle_radius))
    planner = getattr(geom, "planner", "rules")
    action, index, trajectory, by = decide(
        scene, workspace, planner, settings, geom.farthest_points
    )
    return geom, workspace, action, scene.groups[index], trajectory, by


def _motion_job(
    geom: CellGeometry,
    workspace: Any,
    action: str,
    group: Any,
    pool: WorkerPool,
    settings: ServiceSettings,
    trajectory: int | None = None,
) -> Any:
    pipeline = require("planner.pipeline")
    tree = require("planner.action_tree")
    refiner = thread_refiner(pool, settings, geom.horizon, geom.tool_length)
    start = None if geom.start is None else np.array(geom.start, dtype=float)
    return pipeline.plan_motion(
        group,
        workspace,
        action,
        tree.TreeSettings(k=geom.farthest_points),
        refiner,
        start=start,
        selected=trajectory,
    )


@router.post("/v1/plan", response_model=PlanResponse)
async def plan(
    request: Request,
    settings: ServiceSettings = Depends(get_settings),
    pool: WorkerPool = Depends(get_pool),
) -> PlanResponse:
    """Plan the next motion for a scene in a cell.

    Body: JSON ``{"particles", "particle_radius", "gate": [x, y], "walls": [[[x1, y1],
    [x2, y2]], ...], "tool_length", "farthest_points": 5, "horizon": 50, "start": [x, y,
    theta]}`` or multipart ``image`` plus those fields (each a JSON value; the image needs a
    homography, given as ``H_table_pixel`` or configured).
    """
    body = await read_json_or_image(request, PlanRequest, PlanImageOptions, settings.max_body_bytes)
    deadline = settings.solve_deadline_s
    try:
        geom, workspace, action, group, trajectory, by = await pool.run(
            _scene_job, body, settings, timeout_s=deadline
        )
    except JobTimeout:
        raise DeadlineExceededError(f"the scene did not finish within {deadline} s") from None
    cohesion = cohesion_out(group.cohesion)
    try:
        motion = await pool.run(
            _motion_job,
            geom,
            workspace,
            action,
            group,
            pool,
            settings,
            trajectory,
            timeout_s=deadline,
        )
    except JobTimeout:
        return PlanResponse(
            action=action,
            cohesion=cohesion,
            candidates=[],
            selected=None,
            refined=timeout_refined(deadline),
            decided_by=by,
        )
    return PlanResponse(
        action=action,
        cohesion=cohesion,
        candidates=[np.asarray(c, dtype=float).reshape(-1, 2).tolist() for c in motion.candidates],
        selected=None if motion.selected is None else int(motion.selected),
        refined=refined_out(motion.refined),
        decided_by=by,
    )
