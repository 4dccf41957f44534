"""``POST /v1/plan``: one step of the loop (``planner.loop``): scene -> action (herd/push),
candidate trajectories, MPC refinement and the executable stroke.

Two worker jobs under the outer deadline: (1) the scene and the task decision with both
tools held (``service.task_planning``; ``"planner": "rules"`` by default: herd while the
target group is far or loose, push when it is near the gate and compact; ``"llm"``: the LLM
the server's settings name, over the knowledge graph with the candidates, falling back to
the rules; with a VLM configured, its start choice for an image with few particles); (2) the
loop's motion and stroke for that decision and candidate (``planner.loop.step``; the herd
strategy: action tree + MPC; ``planner.stroke.plan_stroke``: every rule applied, timed).
When (2) runs past the deadline the answer still carries the action and cohesion, with no
candidates and ``refined.status == "timeout"``. A request naming ``llm`` on a server without
one configured answers 422.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Literal

import numpy as np
from fastapi import APIRouter, Depends, Request

from planner.action_tree import TreeSettings
from planner.camera_scene import perceive_image
from planner.errors import NoParticlesFound
from planner.loop.step import decide_step, one_step_loop
from service.bodies import ImageUpload, read_json_or_image
from service.deps import get_pool, get_settings
from service.errors import DeadlineExceededError, InvalidRequestError
from service.routes.analyze import decode_upload, image_homography, scene_from_request
from service.routes.refine import thread_refiner
from service.schemas import (
    CellGeometry,
    PlanImageOptions,
    PlanRequest,
    PlanResponse,
    RequestCell,
    cohesion_out,
    refined_out,
    stroke_out,
    timeout_refined,
    workspace_from_request,
)
from service.settings import ServiceSettings
from service.task_planning import DecidedBy, decide
from service.workers import JobTimeout, WorkerPool

router = APIRouter(tags=["plan"])


def plan_scene(body: ImageUpload, settings: ServiceSettings) -> Any:
    """The table-frame scene of a ``/v1/plan`` image by the loop's own route
    (``planner.camera_scene.perceive_image``: the table region, the particles on the table
    outside the box, groups outlined from their centres), with the radius perception
    estimates from the image (the request states none).

    Raises:
        InvalidRequestError: no homography (given or configured).
        NoParticlesFound: no particle seen on the table.
    """
    opts: PlanImageOptions = body.options  # type: ignore[assignment]
    H = image_homography(opts, settings)
    if H is None:
        raise InvalidRequestError(
            "planning needs the table frame: give the homography H_table_pixel with the image "
            "or configure SHEEPDOG_H_TABLE_PIXEL"
        )
    rgb, empty = decode_upload(body, settings)
    seen = perceive_image(
        rgb,
        H,
        workspace_from_request(opts, RequestCell.particle_radius_m),
        harmonics=opts.harmonics,
        samples=opts.samples,
        background=empty,
        known_radius=False,
    )
    if seen.scene is None:
        raise NoParticlesFound("no particle seen on the table in the image")
    return seen.scene


def _scene_job(
    body: PlanRequest | ImageUpload, settings: ServiceSettings
) -> tuple[Any, Any, Any, tuple[Literal["herd", "push"], int, int | None, DecidedBy]]:
    geom: CellGeometry = body.options if isinstance(body, ImageUpload) else body
    scene = plan_scene(body, settings) if isinstance(body, ImageUpload) else None
    if scene is None:
        scene = scene_from_request(body, settings)
    workspace = workspace_from_request(geom, float(scene.particle_radius))
    planner = getattr(geom, "planner", "rules")
    image = body if isinstance(body, ImageUpload) else None
    choice = decide(scene, workspace, planner, settings, geom.farthest_points, image)
    return geom, workspace, scene, choice


def _motion_job(
    geom: CellGeometry,
    workspace: Any,
    scene: Any,
    choice: tuple[Literal["herd", "push"], int, int | None, DecidedBy],
    pool: WorkerPool,
    settings: ServiceSettings,
) -> Any:
    """The loop's motion and stroke for the decided action, group and candidate."""
    refiner = thread_refiner(pool, settings, geom.horizon, geom.tool_length)
    start = None if geom.start is None else np.array(geom.start, dtype=float)
    tree = TreeSettings(k=geom.farthest_points)
    loop, obs = one_step_loop(workspace, refiner, tree, start)
    rules = decide_step(loop, scene, obs)  # the step's candidates (those the decision indexes)
    action, index, trajectory, _ = choice
    decision = replace(rules, action=action, group_index=index, trajectory_index=trajectory)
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
        geom, workspace, scene, choice = await pool.run(
            _scene_job, body, settings, timeout_s=deadline
        )
    except JobTimeout:
        raise DeadlineExceededError(f"the scene did not finish within {deadline} s") from None
    action, index, _, by = choice
    cohesion = cohesion_out(scene.groups[index].cohesion)
    try:
        motion, stroke = await pool.run(
            _motion_job, geom, workspace, scene, choice, pool, settings, timeout_s=deadline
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
        stroke=stroke_out(stroke),
    )
