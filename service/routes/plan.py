"""``POST /v1/plan``: one step of the loop (``planner.loop``): scene -> action (herd/push),
candidate trajectories, MPC refinement and the executable stroke.

Two worker jobs under the outer deadline: (1) the scene and the loop's rule-based decision
with both tools held (``planner.loop.step``: herd while the target group is far or loose,
push when it is near the gate and compact); (2) the loop's motion and stroke (the herd
strategy: action tree + MPC; ``planner.stroke.plan_stroke``: every rule applied, timed).
When (2) runs past the deadline the answer still carries the action and cohesion, with no
candidates and ``refined.status == "timeout"``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Literal

import numpy as np
from fastapi import APIRouter, Depends, Request

from planner.action_tree import TreeSettings
from planner.loop.step import decide_step, one_step_loop
from service.bodies import ImageUpload, read_json_or_image
from service.deps import get_pool, get_settings
from service.errors import DeadlineExceededError, InvalidRequestError
from service.routes.analyze import scene_from_request
from service.routes.refine import thread_refiner
from service.schemas import (
    CellGeometry,
    PlanImageOptions,
    PlanRequest,
    PlanResponse,
    cohesion_out,
    refined_out,
    stroke_out,
    timeout_refined,
    workspace_from_request,
)
from service.settings import ServiceSettings
from service.workers import JobTimeout, WorkerPool

router = APIRouter(tags=["plan"])


def decide(scene: Any, workspace: Any) -> tuple[Literal["herd", "push"], int]:
    """The loop's herd/push choice and target group index for ``scene`` (both tools held)."""
    loop, obs = one_step_loop(workspace, None, TreeSettings())  # type: ignore[arg-type]
    decision = decide_step(loop, scene, obs)
    return "push" if decision.action == "push" else "herd", int(decision.group_index or 0)


def _scene_job(
    body: PlanRequest | ImageUpload, settings: ServiceSettings
) -> tuple[Any, Any, Literal["herd", "push"], Any]:
    scene = scene_from_request(body, settings)
    if scene.frame != "table":
        raise InvalidRequestError(
            "planning needs the table frame: give the homography H_table_pixel with the image "
            "or configure "
            "SHEEPDOG_H_TABLE_PIXEL"
        )
    geom: CellGeometry = body.options if isinstance(body, ImageUpload) else body
    workspace = workspace_from_request(geom, float(scene.particle_radius))
    action, index = decide(scene, workspace)
    return geom, workspace, action, scene


def _motion_job(
    geom: CellGeometry,
    workspace: Any,
    action: str,
    scene: Any,
    pool: WorkerPool,
    settings: ServiceSettings,
) -> Any:
    """The loop's motion and stroke for the decided action (its target group's index is
    decided again by the same rules: the decision is deterministic)."""
    refiner = thread_refiner(pool, settings, geom.horizon, geom.tool_length)
    start = None if geom.start is None else np.array(geom.start, dtype=float)
    tree = TreeSettings(k=geom.farthest_points)
    loop, obs = one_step_loop(workspace, refiner, tree, start)
    decision = decide_step(loop, scene, obs)
    decision = replace(decision, action=action)
    motion = loop.motion(decision, scene, obs)
    return motion, loop.stroke(motion, scene, obs)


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
        geom, workspace, action, scene = await pool.run(
            _scene_job, body, settings, timeout_s=deadline
        )
    except JobTimeout:
        raise DeadlineExceededError(f"the scene did not finish within {deadline} s") from None
    _, index = decide(scene, workspace)
    cohesion = cohesion_out(scene.groups[index].cohesion)
    try:
        motion, stroke = await pool.run(
            _motion_job, geom, workspace, action, scene, pool, settings, timeout_s=deadline
        )
    except JobTimeout:
        return PlanResponse(
            action=action,
            cohesion=cohesion,
            candidates=[],
            selected=None,
            refined=timeout_refined(deadline),
        )
    return PlanResponse(
        action=action,
        cohesion=cohesion,
        candidates=[np.asarray(c, dtype=float).reshape(-1, 2).tolist() for c in motion.candidates],
        selected=None if motion.selected is None else int(motion.selected),
        refined=refined_out(motion.refined),
        stroke=stroke_out(stroke),
    )
