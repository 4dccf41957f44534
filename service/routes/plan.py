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
from service.task_planning import DecidedBy, decide
from service.workers import JobTimeout, WorkerPool

router = APIRouter(tags=["plan"])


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
    image = body if isinstance(body, ImageUpload) else None
    action, index, trajectory, by = decide(
        scene, workspace, planner, settings, geom.farthest_points, image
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
