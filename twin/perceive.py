"""The loop's eyes: camera image (or the true state) -> table-frame ``Scene`` of the particles
left on the table. Particles already in the box are visible to the camera too; they are
dropped by their table-frame position, so the planner only sees the pile it must herd.

The calibration (``planner.calibration.CameraCalibration``) tells where the table top is in
the image (its outline, a little inset, is the segmentation's region) and
undistorts the detected centres before the homography."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.calibration import CameraCalibration, table_region
from planner.errors import NoParticlesFound
from planner.on_table import centres_on_table
from planner.perception import SegmentationSettings, detect_particles
from planner.scene import Scene, scene_from_particles
from planner.table_tracker import TableTracker
from planner.workspace import Workspace

TABLE_MARGIN_M = 0.002
LOOP_PIXELS_PER_RADIUS = 6.0
"""Raster resolution of the loop's group outlines: 6 pixels per radius, finer than the
camera's 5.4 (cohesiveness within 0.003 of the default 8 on ten twin piles, about 20 %
faster)."""


@dataclass(frozen=True)
class Perceived:
    """One perception result: the scene (None when nothing is on the table) and the centres."""

    scene: Scene | None
    centres: np.ndarray  # (n, 2) table frame, metres, particles seen on the table


_REGIONS: dict[tuple, np.ndarray] = {}


def _cached_region(
    calibration: CameraCalibration, workspace: Workspace, shape: tuple[int, int]
) -> np.ndarray:
    """``table_region`` remembered for the last few calibrations (the loop asks every frame)."""
    key = (calibration.H_table_pixel.tobytes(), calibration.K.tobytes(),
           calibration.distortion, workspace, tuple(shape))  # fmt: skip
    region = _REGIONS.get(key)
    if region is None:
        if len(_REGIONS) >= 8:
            _REGIONS.clear()
        region = _REGIONS[key] = table_region(calibration, workspace, shape)
        region.setflags(write=False)
    return region


def centres_from_image(
    image: np.ndarray,
    calibration: CameraCalibration | np.ndarray,
    workspace: Workspace,
    settings: SegmentationSettings | None = None,
    background: np.ndarray | None = None,
    tracker: TableTracker | None = None,
) -> np.ndarray:
    """Particle centres (n, 2) seen on the table in a top-down image, table frame, metres.

    ``calibration`` may be a bare ``H_table_pixel`` (an ideal lens); ``tracker`` keeps the
    table's colour model between the frames of one episode (``planner.table_tracker``).
    """
    if not isinstance(calibration, CameraCalibration):
        calibration = CameraCalibration(np.asarray(calibration, float), np.eye(3))
    region = _cached_region(calibration, workspace, image.shape[:2])
    try:
        det = detect_particles(
            image, settings or SegmentationSettings(), region, background, tracker
        )
    except NoParticlesFound:
        return np.zeros((0, 2))
    xy, _ = centres_on_table(
        det.centres_px, det.mask, calibration, workspace, -TABLE_MARGIN_M, det.radius_px
    )
    return xy


def perceive(
    centres: np.ndarray, workspace: Workspace, harmonics: int, samples: int = 64
) -> Perceived:
    """Group the centres on the table into a scene (None when there are none)."""
    if centres.shape[0] == 0:
        return Perceived(None, centres)
    try:
        scene = scene_from_particles(
            centres,
            workspace.particle_radius_m,
            harmonics=harmonics,
            samples=samples,
            min_particles=1,
            pixels_per_radius=LOOP_PIXELS_PER_RADIUS,
        )
    except NoParticlesFound:
        return Perceived(None, centres)
    return Perceived(scene, centres)
