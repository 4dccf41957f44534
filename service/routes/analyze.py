"""``POST /v1/analyze`` and ``POST /v1/analyze:batch``: groups, contours and cohesion.

Input is a JSON sim state (particle centres in the table frame, metres) or a multipart
``image`` (PNG/JPEG), optionally with a ``background`` file part: a frame of the empty
table of the same size, which then gives the table's colour instead of the estimate.
Image results are in pixels unless a homography is given in the form (``H_table_pixel``)
or configured (``SHEEPDOG_H_TABLE_PIXEL``); then in the table frame. Decoding and the
scene computation run on the worker pool, under the outer deadline.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi import APIRouter, Depends, Request

from service.bodies import ImageUpload, read_json_or_image
from service.deps import get_pool, get_settings
from service.errors import DeadlineExceededError
from service.images import decode_image
from service.planner_access import require
from service.schemas import (
    AnalyzeBatchRequest,
    AnalyzeBatchResponse,
    AnalyzeRequest,
    AnalyzeResponse,
    ImageOptions,
    ParticlesScene,
)
from service.settings import ServiceSettings
from service.workers import JobTimeout, WorkerPool

router = APIRouter(tags=["analyze"])


def image_homography(opts: ImageOptions, settings: ServiceSettings) -> np.ndarray | None:
    """The image's ``H_table_pixel``: the form's, else the server's configured one, else None."""
    H = opts.H_table_pixel if opts.H_table_pixel is not None else settings.H_table_pixel
    return None if H is None else np.array(H, dtype=float)


def decode_upload(
    body: ImageUpload, settings: ServiceSettings
) -> tuple[np.ndarray, np.ndarray | None]:
    """The uploaded image and the optional ``background`` frame, decoded (RGB uint8) under the
    pixel cap."""
    rgb = decode_image(body.data, settings.max_image_pixels, body.content_type)
    empty = None
    if body.background is not None:
        empty = decode_image(body.background, settings.max_image_pixels, None)
    return rgb, empty


def scene_from_request(body: ParticlesScene | ImageUpload, settings: ServiceSettings) -> Any:
    """Build a ``planner.scene.Scene`` from either request form (runs on a worker): for
    ``/v1/analyze``, an image gives pixel-frame groups without a homography (the spec), the
    table frame with one."""
    scene_mod = require("planner.scene")
    if isinstance(body, ImageUpload):
        opts: ImageOptions = body.options
        rgb, empty = decode_upload(body, settings)
        H = image_homography(opts, settings)
        perception = require("planner.perception")
        return scene_mod.scene_from_image(
            rgb,
            settings=perception.SegmentationSettings(),
            background=empty,
            H_table_pixel=H,
            harmonics=opts.harmonics,
            samples=opts.samples,
        )
    return scene_mod.scene_from_particles(
        np.array(body.particles, dtype=float),
        body.particle_radius,
        harmonics=body.harmonics,
        samples=body.samples,
    )


def scene_response(scene: Any) -> AnalyzeResponse:
    """The spec's analyze JSON, via the planner's own ``scene_to_dict``."""
    return AnalyzeResponse.model_validate(require("planner.scene").scene_to_dict(scene))


def _analyze_job(body: AnalyzeRequest | ImageUpload, settings: ServiceSettings) -> AnalyzeResponse:
    return scene_response(scene_from_request(body, settings))


def _batch_job(req: AnalyzeBatchRequest) -> AnalyzeBatchResponse:
    """All scenes through ``planner.batch.scenes_from_particles``: one vectorised pass (one
    mosaic raster, one FFT for every group) instead of one scene at a time. A scene the
    planner refuses raises ``InvalidScene`` naming its index (422 problem+json)."""
    batch = require("planner.batch")

    def option(scene: ParticlesScene, name: str) -> int:
        return int(getattr(scene if name in scene.model_fields_set else req, name))

    scenes = batch.scenes_from_particles(
        [np.array(s.particles, dtype=float) for s in req.scenes],
        [s.particle_radius for s in req.scenes],
        harmonics=[option(s, "harmonics") for s in req.scenes],
        samples=[option(s, "samples") for s in req.scenes],
    )
    return AnalyzeBatchResponse(results=[scene_response(scene) for scene in scenes])


@router.post("/v1/analyze", response_model=AnalyzeResponse)
async def analyze(
    request: Request,
    settings: ServiceSettings = Depends(get_settings),
    pool: WorkerPool = Depends(get_pool),
) -> AnalyzeResponse:
    """Groups (largest first), each with contour, Fourier coefficients, areas and cohesion.

    Body: JSON ``{"particles": [[x, y], ...], "particle_radius": r, "harmonics": 5,
    "samples": 64}`` or multipart ``image`` (+ optional ``harmonics``, ``samples``,
    ``H_table_pixel`` fields, each a JSON value).
    """
    body = await read_json_or_image(request, AnalyzeRequest, ImageOptions, settings.max_body_bytes)
    try:
        return await pool.run(_analyze_job, body, settings, timeout_s=settings.solve_deadline_s)
    except JobTimeout:
        raise DeadlineExceededError(
            f"the analysis did not finish within {settings.solve_deadline_s} s"
        ) from None


@router.post("/v1/analyze:batch", response_model=AnalyzeBatchResponse)
async def analyze_batch(
    req: AnalyzeBatchRequest,
    settings: ServiceSettings = Depends(get_settings),
    pool: WorkerPool = Depends(get_pool),
) -> AnalyzeBatchResponse:
    """Many particle scenes in one request and one worker job; results in request order.

    Options given on a scene override the request-level ``harmonics``/``samples``. The
    numpy/OpenCV work is vectorised across the scenes (``planner.batch``); each result
    equals the single ``/v1/analyze`` answer for that scene. A scene the planner refuses
    answers 422 naming its index (``scene 3: ...``).
    """
    try:
        return await pool.run(_batch_job, req, timeout_s=settings.solve_deadline_s)
    except JobTimeout:
        raise DeadlineExceededError(
            f"the batch did not finish within {settings.solve_deadline_s} s"
        ) from None
